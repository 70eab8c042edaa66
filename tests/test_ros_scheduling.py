"""scheduler_node with any scheduling parameter names and units, over real DDS.

The scheduler takes the names of its scheduling inputs from the controller file's
blocks, their topics from ``scheduling_topics`` / the file's ``meta.scheduling`` /
``/flight/NAME``, and converts the SI topic values into each block's units. Checked
with the hand-made PI controller of tests/_ros_fixtures.py renamed to blocks ``M``
(Mach) and ``h`` in feet: it must command exactly what the original (``mach``,
``altitude`` in m) commands on the same flight.
"""

import math
import time

import numpy as np
import pytest

from _ros_fixtures import rename_blocks, write_pi_controller
from lpv_design.errors import ModelFileError
from lpv_design.units import FT, PSF, UnitsError, rate_units, si_to_units_factor
from sim_nodes.demo_flight import LoopHarness, default_domain_id, run_lockstep
from sim_nodes.offline import ensure_trim_schedule
from lpv_ros.scheduling_topics import parse_topic_items, resolve_topics

pytestmark = [pytest.mark.ros, pytest.mark.realtime]

STEP = math.radians(5.0)
ERROR, OK = 2, 0
RENAME = {"mach": ("M", "1"), "altitude": ("h", "ft")}


def test_units_helper_converts_the_declared_units_and_refuses_others():
    assert si_to_units_factor("ft") * 0.3048 == pytest.approx(1.0, rel=1e-15)
    assert si_to_units_factor("kft") == pytest.approx(1.0 / 304.8, rel=1e-15)
    assert si_to_units_factor("ft/s") == si_to_units_factor("ft")
    # 1 psf = 1 lbf / ft^2 = 47.880258980 Pa
    assert PSF == pytest.approx(47.880258980335840, rel=1e-12)
    assert si_to_units_factor("Pa") == si_to_units_factor("1") == si_to_units_factor("m") == 1.0
    assert rate_units("1") == "1/s" and rate_units("ft") == "ft/s"
    with pytest.raises(UnitsError, match=r"unknown units 'furlong'.*known units are .*'ft'"):
        si_to_units_factor("furlong")


def test_topics_from_parameter_then_meta_then_default():
    topics, origin, unused = resolve_topics(
        ("M", "h", "qbar"), ["M=/air/mach", " spare = /x "],
        {"scheduling": {"h": {"topic": "/air/alt"}, "M": {"topic": "/ignored"}}}, "k.yaml")
    assert topics == {"M": "/air/mach", "h": "/air/alt", "qbar": "/flight/qbar"}
    assert origin == {"M": "parameter", "h": "meta", "qbar": "default"}
    assert unused == ["spare"]
    for bad in (["mach"], ["=/flight/mach"], ["mach="], ["a=/x", "a=/y"]):
        with pytest.raises(ValueError, match="parameter scheduling_topics"):
            parse_topic_items(bad)
    with pytest.raises(ModelFileError, match=r"k\.yaml: field 'meta\.scheduling\.h\.topic'"):
        resolve_topics(("h",), [], {"scheduling": {"h": {"topic": 3}}}, "k.yaml")
    # the units the design commands record must be the block's
    rec = {"scheduling": {"h": {"units": "m", "topic": "/flight/altitude"}}}
    assert resolve_topics(("h",), [], rec, "k.yaml", {"h": "m"})[0] == {"h": "/flight/altitude"}
    with pytest.raises(ModelFileError, match=r"meta\.scheduling\.h\.units': 'm' differs from "
                                             r"the units of block 'h' \('ft'\)"):
        resolve_topics(("h",), [], rec, "k.yaml", {"h": "ft"})


@pytest.fixture
def pi_pair(tmp_path):
    """The PI controller with the F-16 trim table, and its M / h [ft] twin (h's topic in
    the file's meta)."""
    ctrl, _ = ensure_trim_schedule(write_pi_controller(tmp_path / "pi.yaml", kp=2.0, ki=8.0),
                                   tmp_path)
    renamed = rename_blocks(ctrl, tmp_path / "pi_Mh.yaml", RENAME,
                            meta={"scheduling": {"h": {"topic": "/flight/altitude"}}})
    return ctrl, renamed


def test_renamed_controller_in_feet_commands_what_the_original_does(pi_pair):
    ctrl, renamed = pi_pair
    n = 300
    # Mach and altitude ramp: theta sweeps, the trim table and the LFT are evaluated off-grid;
    # the 5 deg/s doublet drives the elevator into its rate and magnitude limits (anti-windup)
    kw = dict(model="f16_paper_lpv", mach=0.45, altitude_m=2000.0, profile="doublet",
              amplitude=STEP, start_s=0.5, width_s=0.8,
              plant_extra={"mach_rate": 0.05, "climb_rate": 300.0},
              scheduler_extra={"diagnostics_period_s": 0.2})
    ref, ref_diags = run_lockstep(ctrl, n, **kw)
    kw["scheduler_extra"] = {**kw["scheduler_extra"], "scheduling_topics": ["M=/flight/mach"]}
    arr, diags = run_lockstep(renamed, n, **kw)
    du = float(np.max(np.abs(arr["elevator"] - ref["elevator"])))
    print(f"renamed (M, h [ft]) vs original (mach, altitude [m]) controller over {n} lockstep "
          f"samples: max |delta elevator| {du:.3e} rad (elevator range "
          f"{np.ptp(ref['elevator']):.4f} rad)")
    assert arr["elevator"].shape == (n,)
    assert np.ptp(ref["elevator"]) > 0.01            # the doublet really moved the controller
    assert du < 1e-9
    last = [d[4] for d in ref_diags if d[1].startswith("scheduler_node")][-1]
    assert int(last["limited_samples"]) > 0, last["limited_samples"]     # the rate limit acted
    sched = [d[4] for d in diags if d[1].startswith("scheduler_node") and "h" in d[4]
             and d[4]["h"] != "none"]
    assert sched, "no scheduler diagnostics with the scheduling values"
    d = sched[-1]
    assert d["h_units"] == "ft" and d["M_units"] == "1"
    assert d["h_topic"] == "/flight/altitude" and d["M_topic"] == "/flight/mach"
    # the altitude flown (m) seen by the controller in feet; the last diagnostics may carry
    # the plant's sample after the recording stopped (one ramp step, measured in a CI run)
    alt = arr["altitude"]
    step = float(np.abs(np.diff(alt)).max())
    assert (alt.min() - step) / FT - 1e-6 <= float(d["h"]) <= (alt.max() + step) / FT + 1e-6
    assert "h_rate_per_s" in d and "M_rate_per_s" in d and "altitude_rate_per_s" not in d


def _publishers(h, topics):
    from std_msgs.msg import Float64

    from lpv_ros.ros_common import DATA_QOS

    pubs = {t: h.recorder.create_publisher(Float64, t, DATA_QOS) for t in topics}
    return lambda t, v: pubs[t].publish(Float64(data=float(v)))


def _wait_diag(h, pred, timeout=10.0, what="diagnostics"):
    found = []

    def check(r):
        for d in r.diagnostics:
            if d[1].startswith("scheduler_node") and pred(d):
                found.append(d)
                return True
        return False

    h.wait_for(check, timeout, what)
    return found[0]


def test_unlisted_block_subscribes_flight_name_and_is_converted(pi_pair, tmp_path):
    _, renamed = pi_pair
    plain = rename_blocks(renamed, tmp_path / "pi_plain.yaml", {})    # no meta topic for h...
    import yaml
    data = yaml.safe_load(plain.read_text())
    data["meta"].pop("scheduling")
    plain.write_text(yaml.safe_dump(data))
    sched = {"controller_file": str(plain), "rate_hz": 50.0, "autostart": True,
             "stale_timeout_s": 1.0, "diagnostics_period_s": 0.2,
             "scheduling_topics": ["M=/air/mach"]}
    with LoopHarness(scheduler=sched, domain_id=default_domain_id(31)) as h:
        pub = _publishers(h, ("/air/mach", "/flight/h"))
        h.wait_for(lambda r: h.nodes["scheduler"].state_label == "active", 10.0, "active")
        for _ in range(100):
            pub("/air/mach", 0.55)
            pub("/flight/h", 3000.0)                  # m on the topic
            h.publish("q", 0.0)
            h.publish("q_cmd", 0.01)
            time.sleep(0.01)
            if len(h.rec.data["elevator"]) > 20:
                break
        d = _wait_diag(h, lambda d: d[4].get("h", "none") != "none", what="h received")
        assert d[4]["h_topic"] == "/flight/h" and d[4]["M_topic"] == "/air/mach"
        assert float(d[4]["h"]) == pytest.approx(3000.0 / FT, rel=1e-14)
        assert float(d[4]["M"]) == 0.55
        assert len(h.rec.data["elevator"]) > 0


def test_unknown_unit_is_refused_naming_block_and_units(pi_pair, tmp_path):
    _, renamed = pi_pair
    bad = tmp_path / "pi_furlong.yaml"
    bad.write_text(renamed.read_text().replace("units: ft", "units: furlong"))
    assert "furlong" in bad.read_text()
    sched = {"controller_file": str(bad), "autostart": True, "diagnostics_period_s": 0.2}
    with LoopHarness(scheduler=sched, domain_id=default_domain_id(32)) as h:
        d = _wait_diag(h, lambda d: d[2] == ERROR, what="ERROR diagnostics")
        print(d[3])
        assert d[4]["state"] == "unconfigured" and h.nodes["scheduler"].runtime is None
        assert str(bad) in d[3] and "'h'" in d[3] and "furlong" in d[3]
        assert "field 'blocks[1].units'" in d[3]
