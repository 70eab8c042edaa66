"""Plant and controller on separate hosts (Linux network namespaces), a 0.5 s link cut.

First the emulated link itself, measured with timestamped UDP datagrams
between two namespace hosts (independent of DDS): undisturbed < 2 ms, 20 ± 4 ms
and 20 % loss as set, a cut delivers nothing.

The plant (with pilot) and the scheduler run in two network namespaces joined
by the userspace link of :mod:`sim_nodes.hosts` (DDS over UDP only), QoS as
deployed across hosts (best effort, DDS deadline and liveliness lease). A
0.5 s cut of the link: the scheduler holds the trim and reports ERROR on
/diagnostics (with the DDS deadline events), then resumes bumplessly and the
loop runs again. Skipped only where namespaces cannot be made (the reason
says why).
"""

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from _ros_fixtures import trim_table, write_pi_controller
from sim_nodes.demo_flight import default_domain_id
from sim_nodes import hosts
from sim_nodes.distributed import DistributedLoop, LoopConfig, link_cut_stats, loop_stats

REASON = hosts.unavailable()
pytestmark = [pytest.mark.ros, pytest.mark.realtime, pytest.mark.netns,
              pytest.mark.skipif(REASON is not None, reason=f"no network namespaces: {REASON}")]
MS = 1_000_000


RECEIVER = """
import json, socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("0.0.0.0", 9999))
s.settimeout(1.0)
print("ready", flush=True)
got = []
try:
    while True:
        data, _ = s.recvfrom(64)
        got.append((int(data), time.time_ns()))
except socket.timeout:
    pass
print(json.dumps(got))
"""
SENDER = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for _ in range(int(sys.argv[2])):
    s.sendto(str(time.time_ns()).encode(), (sys.argv[1], 9999))
    time.sleep(0.001)
"""


def _udp_one_way(h, n):
    """Send ``n`` timestamped UDP datagrams from host a to host b: (delivered, delays in s)."""
    rx = h.popen("b", [sys.executable, "-c", RECEIVER], stdout=subprocess.PIPE, text=True,
                 rt_priority=10)
    assert rx.stdout.readline().strip() == "ready"
    tx = h.popen("a", [sys.executable, "-c", SENDER, h.address("b"), str(n)], rt_priority=10)
    assert tx.wait(timeout=60) == 0
    got = json.loads(rx.communicate(timeout=30)[0])
    return len(got), np.array([(b - a) / 1e9 for a, b in got])


def test_the_link_delays_drops_and_cuts_as_set():
    """The userspace link against UDP datagrams timed on both sides (independent of DDS)."""
    with hosts.Hosts(["a", "b"], seed=3, rt_priority=10) as h:
        n, d0 = _udp_one_way(h, 500)
        assert n == 500 and np.median(d0) < 2e-3, (n, np.median(d0))
        h.impair(delay_s=0.020, jitter_s=0.004, loss=0.2)
        n, d = _udp_one_way(h, 2000)
        assert abs(n / 2000 - 0.8) < 0.035, n                 # binomial sd 0.009
        q = {p: round(float(np.percentile(d, p)), 4) for p in (0, 5, 50, 90, 95, 99, 100)}
        # never earlier than delay - jitter (the link's own doing, load cannot shorten it);
        # the bulk within delay + jitter + the undisturbed delay + 3 ms, the jitter really
        # spread (uniform +-4 ms: 5-95 % spread 7.2 ms). Not the far tail: on the loaded
        # 2-core VM a few % of datagrams wait for a CPU (a CI run: p99 > 34 ms, max 54 ms)
        assert 0.016 <= d.min(), q
        inside = np.mean(d <= 0.024 + np.median(d0) + 3e-3)
        assert inside >= 0.9 and q[95] - q[5] > 0.005, (inside, q)
        assert abs(np.median(d) - 0.020 - np.median(d0)) < 2e-3, q
        h.impair(cut=True)
        n, _ = _udp_one_way(h, 300)
        assert n == 0
        with pytest.raises(ValueError, match="jitter_s"):
            h.impair(cut=False, delay_s=0.001, jitter_s=0.002)


def test_link_cut_holds_trim_then_recovers_bumplessly(tmp_path):
    ctrl = write_pi_controller(tmp_path / "pi.yaml", trim=trim_table(), kp=0.6, ki=3.0)
    cfg = LoopConfig(controller_file=str(ctrl), rate_hz=100.0, model="f16_paper_lpv",
                     profile="step", amplitude=0.05, start_s=0.5, stale_timeout_s=0.2,
                     deadline_s=0.2, lease_s=0.4, domain_id=default_domain_id(47),
                     rt_priority=10)
    with DistributedLoop(cfg, tmp_path / "run", seed=1) as loop:
        loop.wait_loop(timeout=90.0, n=100)
        time.sleep(2.0)
        frames = loop.hosts.stats()["forwarded"]
        cut = loop.impair(cut=True)
        time.sleep(0.5)
        restore = loop.impair(cut=False)
        time.sleep(3.0)
        link = loop.hosts.stats()
        plant, control = loop.events("plant"), loop.events("control")
        assert not loop.alive(), loop.alive()
    assert all(rc == 0 for rc in loop.returncodes.values()), loop.returncodes
    assert frames > 1000 and link["cut"] > 50, link         # the data went over the link

    st = link_cut_stats(control, plant, cut, restore)
    # hold trim + ERROR during the cut, with the DDS deadline events
    assert st["error_after_ms"] < 1000.0, st
    assert "fail-safe: holding trim" in st["error_message"], st
    # the DDS deadline event is reported during the cut or just after (not necessarily in
    # the first ERROR: the stale-input watchdog and the deadline fire after the same 0.2 s
    # silence, and on a loaded machine either can be dispatched first)
    assert st["dds_event_reported"] and st["deadline_missed_reported"] >= 1, st
    assert st["commands_during_cut"] > 0 and st["last_command_in_cut_minus_trim_rad"] == 0.0, st
    assert st["plant_command_gap_ms"] > 400.0, st           # nothing reached the plant
    plant_diag = [d for d in plant["d"] if d[2].startswith("plant_node")]
    assert int(plant_diag[-1][4]["command_deadline_missed"]) >= 1, plant_diag[-1]
    # recovery: no more ERROR, no step at the resume, the loop answers the plant again
    assert st["ok_after_restore_ms"] < 2000.0, st
    assert st["resume_step_rad"] < 2e-3, st                 # rate limit: 10.5 mrad/sample
    after = loop_stats(plant, restore + 1000 * MS, restore + 2500 * MS)
    assert after["samples"] > 50 and after["missed_pct"] < 40.0, after
    assert after["latency_ms_median"] < 50.0, after
