"""Separate hosts on one Linux machine: network namespaces joined by an impaired Ethernet link.

Every host is a network namespace with one interface ``eth0`` (10.<net>.0.<k>/24,
default route on it, so DDS multicast discovery and unicast data go over UDP on
that interface) attached by a veth pair to a *link* namespace. There a
userspace switch (:func:`switch_main`, ``python -m sim_nodes.hosts switch``)
forwards every Ethernet frame (to the port that has the destination address, as
a learning switch; multicast and unknown to all other ports) through a seeded
impairment: fixed delay, uniform jitter (``delay ± jitter``; frames may
reorder, as with ``tc netem``), random loss, and a cut (drop everything). It
is used instead of ``tc netem`` because kernels without ``sch_netem``
(``CONFIG_NET_SCH_NETEM`` unset, as on the CI machine) cannot delay frames;
namespaces, veth and ``AF_PACKET`` sockets are enough.

Processes are started in a host with ``ip netns exec`` (:meth:`Hosts.popen`);
the ROS environment for them turns off Fast DDS's shared-memory transport
(``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: the namespaces share ``/dev/shm``, real
hosts do not).

Needs root, ``ip`` (iproute2) and a kernel that allows network namespaces:
:func:`unavailable` says why not.
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import random
import select
import socket
import subprocess
import sys
import time
from dataclasses import asdict, dataclass

_ETH_P_ALL = 0x0003
_PACKET_OUTGOING = 4


@dataclass
class Impairment:
    """Per-direction impairment of every frame between two ports."""

    delay_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    cut: bool = False

    def check(self):
        """Raise ``ValueError`` naming the field of an impossible value."""
        for name in ("delay_s", "jitter_s"):
            v = getattr(self, name)
            if not 0.0 <= v <= 10.0:
                raise ValueError(f"impairment {name}={v!r} must be in [0, 10] s")
        if self.jitter_s > self.delay_s:
            raise ValueError(f"impairment jitter_s={self.jitter_s!r} must not exceed "
                             f"delay_s={self.delay_s!r}")
        if not 0.0 <= self.loss <= 1.0:
            raise ValueError(f"impairment loss={self.loss!r} must be in [0, 1]")
        return self


class Switch:
    """The link's frame forwarder (runs in the link namespace; ROS-free, one thread).

    Parameters
    ----------
    ports : list of str
        Interface names in this namespace (the link ends of the veth pairs).
    seed : int
        Seed of the loss/jitter draws.
    """

    def __init__(self, ports, seed=0):
        self.rng = random.Random(seed)
        self.imp = Impairment()
        self.socks = {}
        for name in ports:
            s = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(_ETH_P_ALL))
            s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
            s.bind((name, 0))
            s.setblocking(False)
            self.socks[name] = s
        self.queue = []          # (due, seq, port, frame)
        self.ports = {}          # learnt source MAC -> port
        self._seq = 0
        self.stats = {"frames_in": 0, "forwarded": 0, "lost": 0, "cut": 0}

    def receive(self, name):
        """Drain one port; queue each frame (delay from its own arrival) or drop it."""
        s = self.socks[name]
        while True:
            try:
                frame, addr = s.recvfrom(65535)
            except BlockingIOError:
                return
            now = time.monotonic()
            if addr[2] == _PACKET_OUTGOING:
                continue
            self.stats["frames_in"] += 1
            self.ports[frame[6:12]] = name
            dst = None if frame[0] & 1 else self.ports.get(frame[:6])
            imp = self.imp
            for other in self.socks if dst is None else (dst,):
                if other == name:
                    continue
                if imp.cut:
                    self.stats["cut"] += 1
                    continue
                if imp.loss and self.rng.random() < imp.loss:
                    self.stats["lost"] += 1
                    continue
                d = imp.delay_s
                if imp.jitter_s:
                    d += self.rng.uniform(-imp.jitter_s, imp.jitter_s)
                self._seq += 1
                heapq.heappush(self.queue, (now + d, self._seq, other, frame))

    def send_due(self, now):
        """Send every queued frame whose time has come; returns the next due time or None."""
        q = self.queue
        while q and q[0][0] <= now:
            _, _, port, frame = heapq.heappop(q)
            try:
                self.socks[port].send(frame)
                self.stats["forwarded"] += 1
            except OSError:
                self.stats["lost"] += 1
        return q[0][0] if q else None

    def command(self, line):
        """``{"set": {...Impairment fields}}`` or ``{"stats": true}`` -> reply dict."""
        msg = json.loads(line)
        if "set" in msg:
            self.imp = Impairment(**{**asdict(self.imp), **msg["set"]}).check()
        return {"impairment": asdict(self.imp), "applied_ns": time.time_ns(), **self.stats}

    def run(self, control):
        """Forward until ``control`` (a text stream of JSON lines; replies on stdout) closes."""
        fds = {s.fileno(): n for n, s in self.socks.items()}
        ctl = control.fileno()
        while True:
            now = time.monotonic()
            nxt = self.send_due(now)
            timeout = None if nxt is None else max(0.0, nxt - time.monotonic())
            ready, _, _ = select.select([ctl, *fds], [], [], timeout)
            for fd in ready:
                if fd == ctl:
                    line = control.readline()
                    if not line:
                        return
                    try:
                        reply = self.command(line)
                    except (ValueError, TypeError, KeyError) as exc:
                        reply = {"error": str(exc)}
                    sys.stdout.write(json.dumps(reply) + "\n")
                    sys.stdout.flush()
                else:
                    self.receive(fds[fd])


def tx_checksum_off(interface):
    """Compute transmit checksums in software on ``interface`` (``ethtool -K <if> tx off``).

    A veth hands the kernel's *partial* UDP checksums on to the peer, and the
    switch re-sends frames as they are: the receiving host would drop them as
    corrupt. One ``SIOCETHTOOL``/``ETHTOOL_STXCSUM`` ioctl, in the caller's
    network namespace.
    """
    import ctypes
    import fcntl
    import struct

    value = ctypes.create_string_buffer(struct.pack("II", 0x17, 0), 8)   # ETHTOOL_STXCSUM, off
    ifreq = struct.pack("16sP", interface.encode(), ctypes.addressof(value)).ljust(40, b"\0")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        fcntl.ioctl(s.fileno(), 0x8946, ifreq)                            # SIOCETHTOOL


def switch_main(argv=None):
    """``python -m sim_nodes.hosts switch --ports a,b[,c] [--seed N]`` (in the link namespace),
    ``python -m sim_nodes.hosts tx-checksum-off IFACE`` (in a host namespace)."""
    ap = argparse.ArgumentParser(description=Switch.__doc__.splitlines()[0])
    ap.add_argument("cmd", choices=["switch", "tx-checksum-off"])
    ap.add_argument("--ports", default="")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("interface", nargs="?")
    args = ap.parse_args(argv)
    if args.cmd == "tx-checksum-off":
        tx_checksum_off(args.interface)
        return 0
    sw = Switch(args.ports.split(","), seed=args.seed)
    sys.stdout.write(json.dumps({"ready": list(sw.socks)}) + "\n")
    sys.stdout.flush()
    sw.run(sys.stdin)
    return 0


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check,
                          timeout=30)


def unavailable():
    """``None`` when namespaces can be made here, else the reason (for a pytest skip)."""
    import shutil

    if shutil.which("ip") is None:
        return "the 'ip' command (iproute2) is not installed"
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"lpvprobe{os.getpid()}"
    try:
        r = _ip("netns", "add", name, check=False)
        if r.returncode != 0:
            return f"the kernel refuses network namespaces: ip netns add: {r.stderr.strip()}"
        r = _ip("-n", name, "link", "add", "p0", "type", "veth", "peer", "name", "p1",
                check=False)
        if r.returncode != 0:
            return f"the kernel refuses veth pairs: {r.stderr.strip()}"
        return None
    finally:
        _ip("netns", "del", name, check=False)


class Hosts:
    """Hosts joined by an impaired link (context manager; tears everything down on exit).

    Parameters
    ----------
    names : sequence of str
        Host names (``eth0`` of host ``k`` gets 10.<net>.0.<k+1>).
    tag : str, optional
        Namespace prefix (default from the pid); namespaces are ``<tag>-<name>`` and
        ``<tag>-link``.
    seed : int
        Seed of the switch's loss/jitter draws.
    rt_priority : int
        > 0: run the switch with ``SCHED_FIFO`` at this priority (a link does not
        wait for a CPU; on a loaded machine a normal-priority switch adds tens of
        ms), and :meth:`popen` may start processes real-time too.
    """

    def __init__(self, names, tag=None, seed=0, rt_priority=0):
        self.names = list(names)
        self.rt_priority = int(rt_priority)
        self.tag = tag or f"lpv{os.getpid() % 100000}"
        self.net = 100 + os.getpid() % 100
        self.seed = seed
        self.link = f"{self.tag}-link"
        self.switch = None
        self._made = []

    def ns(self, name):
        return f"{self.tag}-{name}"

    def address(self, name):
        return f"10.{self.net}.0.{self.names.index(name) + 1}"

    def __enter__(self):
        try:
            _ip("netns", "add", self.link)
            self._made.append(self.link)
            _ip("-n", self.link, "link", "set", "lo", "up")
            ports = []
            for k, name in enumerate(self.names):
                ns = self.ns(name)
                _ip("netns", "add", ns)
                self._made.append(ns)
                port = f"p{k}"
                _ip("-n", self.link, "link", "add", port, "type", "veth", "peer", "name",
                    "eth0", "netns", ns)
                for args in (("-n", self.link, "link", "set", port, "up"),
                             ("-n", ns, "link", "set", "lo", "up"),
                             ("-n", ns, "addr", "add", f"{self.address(name)}/24", "dev",
                              "eth0"),
                             ("-n", ns, "link", "set", "eth0", "up"),
                             ("-n", ns, "route", "add", "default", "dev", "eth0")):
                    _ip(*args)
                subprocess.run(["ip", "netns", "exec", ns, sys.executable, "-m",
                                "sim_nodes.hosts", "tx-checksum-off", "eth0"], check=True,
                               timeout=30, env={**os.environ, "PYTHONPATH": _pythonpath()})
                ports.append(port)
            self.switch = subprocess.Popen(
                ["ip", "netns", "exec", self.link, sys.executable, "-m", "sim_nodes.hosts",
                 "switch", "--ports", ",".join(ports), "--seed", str(self.seed)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                env={**os.environ, "PYTHONPATH": _pythonpath()},
                preexec_fn=realtime(self.rt_priority))
            ready = json.loads(self.switch.stdout.readline() or "{}")
            if ready.get("ready") != ports:
                raise RuntimeError(f"link switch did not start: {ready}")
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def close(self):
        if self.switch is not None and self.switch.poll() is None:
            self.switch.stdin.close()
            try:
                self.switch.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.switch.kill()
                self.switch.wait()
        for ns in reversed(self._made):
            _ip("netns", "del", ns, check=False)
        self._made = []

    def _ask(self, msg):
        self.switch.stdin.write(json.dumps(msg) + "\n")
        self.switch.stdin.flush()
        reply = json.loads(self.switch.stdout.readline())
        if "error" in reply:
            raise ValueError(reply["error"])
        return reply

    def impair(self, **fields):
        """Change the impairment (``delay_s``, ``jitter_s``, ``loss``, ``cut``); returns the
        stats and ``applied_ns``, the switch's ``CLOCK_REALTIME`` when it took effect."""
        return self._ask({"set": fields})

    def stats(self):
        """Switch counters: ``frames_in``, ``forwarded``, ``lost``, ``cut``, ``impairment``."""
        return self._ask({"stats": True})

    def popen(self, name, argv, env=None, rt_priority=0, **kwargs):
        """Start ``argv`` in host ``name`` (``ip netns exec``) with ``env`` (see :func:`ros_env`),
        ``SCHED_FIFO`` at ``rt_priority`` if > 0 (inherited by its threads)."""
        return subprocess.Popen(["ip", "netns", "exec", self.ns(name), *argv],
                                env=env, preexec_fn=realtime(rt_priority), **kwargs)


def realtime(priority):
    """``preexec_fn`` putting the child in ``SCHED_FIFO`` at ``priority`` (None for 0)."""
    if priority <= 0:
        return None

    def setup():
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))

    return setup


def _pythonpath():
    """This checkout first (the switch imports this module by name)."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    rest = os.environ.get("PYTHONPATH")
    return here + (os.pathsep + rest if rest else "")


def ros_env(domain_id, base=None):
    """Environment of a ROS process in a host: UDPv4 only (no shared memory between hosts)."""
    env = dict(os.environ if base is None else base)
    env.update({"ROS_DOMAIN_ID": str(domain_id), "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4",
                "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp", "PYTHONPATH": _pythonpath()})
    return env


if __name__ == "__main__":
    sys.exit(switch_main())
