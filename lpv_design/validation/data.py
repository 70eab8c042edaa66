"""Flight-data input/output for model validation: rosbag2 (MCAP, SQLite3) and CSV.

Reading is split in two explicit steps so that nothing is dropped silently:

1. :func:`read_bag` / :func:`read_csv` return a :class:`RawRecord`: every
   requested topic with its own timestamps (taken from the bag, i.e. the
   recording time of each message) and values, exactly as stored.
2. :func:`align` puts the topics on one uniform time grid. Without
   resampling it only accepts topics that already share a uniform grid
   (within a jitter tolerance) and otherwise raises :class:`DataError` naming
   the topic and the numbers. With ``resample=dt`` it interpolates (commands:
   zero-order hold, measurements: linear) onto a uniform grid over the common
   time span and emits a :class:`DataWarning` that says how many samples were
   interpolated or trimmed. Gaps longer than ``max_gap`` are never bridged.

The writer (:func:`write_bag`, :func:`write_csv`) produces bags of
``std_msgs/msg/Float64`` messages from simulated data (tests, demo).
"""

from __future__ import annotations

import csv
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lpv_design.errors import DataError
from lpv_design.validation import excitation as X

#: Default topic names per role (docs/nodes.md, "Topics").
DEFAULT_TOPICS = {
    "mach": "/flight/mach",
    "altitude": "/flight/altitude",
    "pitch_rate": "/flight/pitch_rate",
    "elevator_cmd": "/control/elevator_cmd",
}

#: Roles held between samples (zero-order hold) when resampling.
HOLD_ROLES = frozenset({"elevator_cmd"})

FLOAT64 = "std_msgs/msg/Float64"


class DataWarning(UserWarning):
    """Data were modified explicitly (resampled, trimmed); the message says how."""


@dataclass(frozen=True)
class RawRecord:
    """Topics as recorded, each with its own time stamps.

    Attributes
    ----------
    signals : dict[str, tuple[ndarray, ndarray]]
        role -> (t [s] shape (n_i,), values shape (n_i,)), t from the bag's
        recording time stamps, relative to ``t_origin_ns`` (kept exact in
        integer ns; float epoch seconds would lose 0.2 us), in recorded order.
    topics : dict[str, str]
        role -> topic name (or CSV column).
    source : str
        File or directory read.
    t_origin_ns : int
        Bag time [ns since epoch] of ``t = 0`` (first message of the
        requested topics); 0 for CSV.
    """

    signals: dict
    topics: dict
    source: str = ""
    t_origin_ns: int = 0


@dataclass(frozen=True)
class FlightData:
    """Uniformly sampled flight data.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Time [s], uniform with step ``dt``.
    dt : float
        Sample time [s].
    values : dict[str, ndarray]
        role -> samples, shape (n,), SI units.
    source : str
        Where the data came from.
    notes : tuple[str, ...]
        Every explicit modification (resampling, trimming) applied.
    t_origin_ns : int
        Bag time [ns since epoch] of ``t = 0``.
    """

    t: np.ndarray
    dt: float
    values: dict
    source: str = ""
    notes: tuple = field(default=())
    t_origin_ns: int = 0

    def __getitem__(self, role):
        try:
            return self.values[role]
        except KeyError:
            raise DataError(f"{self.source}: no signal for role {role!r}; "
                            f"available: {sorted(self.values)}") from None

    @property
    def n(self):
        """Number of samples."""
        return int(self.t.size)


def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _check_topics(topics):
    if topics is None:
        return dict(DEFAULT_TOPICS)
    if isinstance(topics, dict):
        return dict(topics)
    raise DataError(f"topics must be a dict role -> topic name, got {type(topics).__name__}")


def read_bag(path, topics=None):
    """Read Float64 topics from a rosbag2 directory (MCAP or SQLite3).

    Parameters
    ----------
    path : str or Path
        rosbag2 directory (containing ``metadata.yaml``).
    topics : dict[str, str], optional
        role -> topic name; default :data:`DEFAULT_TOPICS`.

    Returns
    -------
    RawRecord
        Per role the bag time stamps [s] and values.

    Raises
    ------
    DataError
        Not a bag, a topic missing (lists the topics present), wrong message
        type, empty topic, non-finite values or non-increasing time stamps.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    path = Path(path)
    topics = _check_topics(topics)
    if not (path / "metadata.yaml").exists():
        raise DataError(f"--bag {path}: not a rosbag2 directory (no metadata.yaml)")
    store = _typestore()
    try:
        with Reader(path) as reader:
            present = {c.topic: c for c in reader.connections}
            conns = {}
            for role, topic in topics.items():
                if topic not in present:
                    raise DataError(f"bag {path}: topic {topic!r} (role {role}) missing; "
                                    f"topics present: {sorted(present)}")
                if present[topic].msgtype != FLOAT64:
                    raise DataError(f"bag {path}: topic {topic!r} has type "
                                    f"{present[topic].msgtype}, expected {FLOAT64}")
                conns[role] = [c for c in reader.connections if c.topic == topic]
            data = {role: ([], []) for role in topics}
            by_topic = {topic: role for role, topic in topics.items()}
            all_conns = [c for cs in conns.values() for c in cs]
            for conn, stamp, raw in reader.messages(connections=all_conns):
                msg = store.deserialize_cdr(raw, conn.msgtype)
                ts, vs = data[by_topic[conn.topic]]
                ts.append(stamp)
                vs.append(msg.data)
    except ReaderError as exc:
        raise DataError(f"bag {path}: unreadable: {exc}") from exc
    signals = {}
    origin = min((ts[0] for ts, _ in data.values() if ts), default=0)
    for role, (ts, vs) in data.items():
        t = np.asarray(ts, dtype=np.int64) - origin
        signals[role] = (_check_signal(path, topics[role], t.astype(float) * 1e-9,
                                       np.asarray(vs, dtype=float)))
    return RawRecord(signals=signals, topics=topics, source=str(path), t_origin_ns=int(origin))


def _check_signal(source, topic, t, v):
    if t.size == 0:
        raise DataError(f"{source}: topic {topic!r} has no messages")
    bad = ~np.isfinite(v)
    if bad.any():
        i = int(np.argmax(bad))
        raise DataError(f"{source}: topic {topic!r} has {int(bad.sum())} non-finite values "
                        f"(first at t={t[i]:.6f} s)")
    d = np.diff(t)
    if (d <= 0).any():
        i = int(np.argmax(d <= 0))
        raise DataError(f"{source}: topic {topic!r} time stamps not strictly increasing at "
                        f"sample {i + 1} (t={t[i]:.9f} -> {t[i + 1]:.9f} s)")
    return t, v


def read_csv(path, topics=None, time_column="time"):
    """Read a CSV fallback file: a time column [s] plus one column per topic.

    Columns are named by topic name (e.g. ``/flight/pitch_rate``) or by role.
    An empty cell means "no sample of this topic at this time" (irregular
    topics); a literal non-finite value is an error.

    Parameters
    ----------
    path : str or Path
    topics : dict[str, str], optional
        role -> column name; default :data:`DEFAULT_TOPICS` (a column named
        like the role is accepted too).
    time_column : str
        Name of the time column [s].

    Returns
    -------
    RawRecord
    """
    path = Path(path)
    topics = _check_topics(topics)
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise DataError(f"CSV {path}: cannot read: {exc}") from exc
    if not rows:
        raise DataError(f"CSV {path}: empty file")
    header = [h.strip() for h in rows[0]]
    if time_column not in header:
        raise DataError(f"CSV {path}: no time column {time_column!r}; columns: {header}")
    it = header.index(time_column)
    signals = {}
    for role, topic in topics.items():
        name = topic if topic in header else (role if role in header else None)
        if name is None:
            raise DataError(f"CSV {path}: column {topic!r} (role {role}) missing; columns: {header}")
        ic = header.index(name)
        ts, vs = [], []
        for lineno, row in enumerate(rows[1:], start=2):
            if len(row) != len(header):
                raise DataError(f"CSV {path}: line {lineno} has {len(row)} fields, "
                                f"header has {len(header)}")
            cell = row[ic].strip()
            if cell == "":
                continue
            try:
                ts.append(float(row[it]))
                vs.append(float(cell))
            except ValueError:
                raise DataError(f"CSV {path}: line {lineno}: not a number in column "
                                f"{name!r} or {time_column!r}: {row[ic]!r}, {row[it]!r}") from None
        signals[role] = _check_signal(path, topic, np.asarray(ts), np.asarray(vs))
    return RawRecord(signals=signals, topics=topics, source=str(path))


def read_record(path, topics=None):
    """Read a rosbag2 directory or (if ``path`` is a ``.csv`` file) a CSV file."""
    path = Path(path)
    if path.is_file() and path.suffix.lower() == ".csv":
        return read_csv(path, topics)
    if not path.exists():
        raise DataError(f"data path {path} does not exist")
    return read_bag(path, topics)


def align(raw, resample=None, jitter_tol=0.01, max_gap=3.0):
    """Put the topics of a raw record on one uniform time grid.

    Parameters
    ----------
    raw : RawRecord
    resample : float, optional
        Target sample time [s]. ``None`` (default): no interpolation; the
        topics must already share one uniform grid (same count, same time
        stamps within ``jitter_tol * dt``, steps within ``jitter_tol * dt`` of
        the median), otherwise :class:`DataError`.
    jitter_tol : float
        Allowed time-stamp jitter as a fraction of the sample time.
    max_gap : float
        Largest allowed interval between samples of a topic, in sample times;
        longer gaps raise :class:`DataError` (never interpolated over).

    Returns
    -------
    FlightData
        Time starts at the first common sample, ``t[0]`` kept (not shifted).

    Warns
    -----
    DataWarning
        When resampling, with the number of samples interpolated and the
        seconds trimmed per topic.
    """
    roles = list(raw.signals)
    if not roles:
        raise DataError(f"{raw.source}: no topics requested")
    if resample is None:
        t0, _ = raw.signals[roles[0]]
        for role in roles:
            t, _ = raw.signals[role]
            if t.size != t0.size:
                counts = {r: int(raw.signals[r][0].size) for r in roles}
                raise DataError(f"{raw.source}: topics have different sample counts {counts}; "
                                f"pass resample=<dt> (CLI --resample DT) to interpolate explicitly")
        if t0.size < 2:
            raise DataError(f"{raw.source}: only {t0.size} sample(s)")
        d = np.diff(t0)
        dt = float(np.median(d))
        worst = float(np.max(np.abs(d - dt)))
        if worst > jitter_tol * dt:
            i = int(np.argmax(np.abs(d - dt)))
            kind = "gap" if d[i] > dt else "irregular step"
            raise DataError(f"{raw.source}: topic {raw.topics[roles[0]]!r} not uniformly sampled: "
                            f"{kind} of {d[i]:.6g} s at t={t0[i]:.6f} s (median step {dt:.6g} s, "
                            f"tolerance {jitter_tol * dt:.3g} s); pass resample=<dt> to interpolate")
        for role in roles[1:]:
            t, _ = raw.signals[role]
            off = float(np.max(np.abs(t - t0)))
            if off > jitter_tol * dt:
                raise DataError(f"{raw.source}: topic {raw.topics[role]!r} time stamps differ from "
                                f"{raw.topics[roles[0]]!r} by up to {off:.6g} s (> {jitter_tol * dt:.3g} s); "
                                f"pass resample=<dt> to interpolate")
        values = {r: raw.signals[r][1].copy() for r in roles}
        n = t0.size
        t = t0[0] + dt * np.arange(n)
        return FlightData(t=t, dt=dt, values=values, source=raw.source, t_origin_ns=raw.t_origin_ns)

    dt = float(resample)
    if not (dt > 0 and math.isfinite(dt)):
        raise DataError(f"resample: sample time must be positive and finite, got {resample!r}")
    start = max(raw.signals[r][0][0] for r in roles)
    stop = min(raw.signals[r][0][-1] for r in roles)
    if stop - start < 2 * dt:
        spans = {raw.topics[r]: (float(raw.signals[r][0][0]), float(raw.signals[r][0][-1])) for r in roles}
        raise DataError(f"{raw.source}: topics do not overlap in time: spans {spans}")
    n = int(math.floor((stop - start) / dt + 1e-9)) + 1
    t = start + dt * np.arange(n)
    values = {}
    notes = []
    for role in roles:
        ts, vs = raw.signals[role]
        gaps = np.diff(ts)
        med = float(np.median(gaps)) if gaps.size else dt
        limit = max_gap * max(dt, med)
        if gaps.size and gaps.max() > limit:
            i = int(np.argmax(gaps))
            raise DataError(f"{raw.source}: topic {raw.topics[role]!r} has a gap of {gaps[i]:.6g} s "
                            f"at t={ts[i]:.6f} s (> max_gap {limit:.6g} s); not interpolated")
        if role in HOLD_ROLES:
            idx = np.searchsorted(ts, t + 1e-9 * dt, side="right") - 1
            idx = np.clip(idx, 0, ts.size - 1)
            values[role] = vs[idx]
            method = "zero-order hold"
        else:
            values[role] = np.interp(t, ts, vs)
            method = "linear"
        trimmed = int(np.sum(ts < t[0] - 1e-9 * dt) + np.sum(ts > t[-1] + 1e-9 * dt))
        j = np.clip(np.searchsorted(ts, t), 1, ts.size - 1) if ts.size > 1 else np.zeros(n, int)
        near = np.minimum(np.abs(ts[j] - t), np.abs(ts[j - 1] - t)) if ts.size > 1 else np.abs(ts[0] - t)
        exact = int(np.sum(near <= 1e-6 * dt))
        notes.append(f"{raw.topics[role]}: {ts.size} samples -> {n} on a {dt:g} s grid by {method}"
                     f" ({trimmed} samples outside the common span [{t[0]:.6f}, {t[-1]:.6f}] s not used"
                     + f", {n - exact} grid points not on a recorded time stamp)")
    msg = f"{raw.source}: resampled explicitly: " + "; ".join(notes)
    warnings.warn(msg, DataWarning, stacklevel=2)
    return FlightData(t=t, dt=dt, values=values, source=raw.source, notes=tuple(notes),
                      t_origin_ns=raw.t_origin_ns)


def load(path, topics=None, resample=None, **kwargs):
    """Read (bag or CSV) and :func:`align` in one call."""
    return align(read_record(path, topics), resample=resample, **kwargs)


def read_excitation(path):
    """The excitation message recorded in a bag (:mod:`lpv_design.validation.excitation`).

    Returns
    -------
    (Excitation, int) or None
        The last message on the excitation topic and its bag time stamp
        [ns since epoch] (the start of the excitation); ``None`` for a CSV
        file or a bag without that topic.

    Raises
    ------
    DataError
        The topic has another message type or an invalid message.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.rosbag2.errors import ReaderError

    path = Path(path)
    if not (path / "metadata.yaml").exists():
        return None
    store = _typestore()
    try:
        with Reader(path) as reader:
            conns = [c for c in reader.connections if c.topic == X.EXCITATION_TOPIC]
            if not conns:
                return None
            if conns[0].msgtype != X.STRING:
                raise DataError(f"bag {path}: topic {X.EXCITATION_TOPIC!r} has type "
                                f"{conns[0].msgtype}, expected {X.STRING}")
            last = None
            for conn, stamp, raw in reader.messages(connections=conns):
                last = (stamp, store.deserialize_cdr(raw, conn.msgtype).data)
    except ReaderError as exc:
        raise DataError(f"bag {path}: unreadable: {exc}") from exc
    if last is None:
        return None
    return X.from_json(last[1], f"bag {path}: {X.EXCITATION_TOPIC}"), int(last[0])


def write_bag(path, signals, topics=None, storage="mcap", t_origin_ns=0, excitation=None):
    """Write Float64 topics to a new rosbag2 directory.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    signals : dict[str, tuple[ndarray, ndarray]]
        role -> (t [s], values). Time stamps are written as the bag's
        recording time (ns).
    topics : dict[str, str], optional
        role -> topic name; default :data:`DEFAULT_TOPICS` for known roles,
        ``/<role>`` otherwise.
    storage : {"mcap", "sqlite3"}
    t_origin_ns : int
        Bag time [ns] of ``t = 0`` (stamps = origin + round(t * 1e9)).
    excitation : (Excitation, float), optional
        The excitation and the time [s] it starts at: written as one
        ``std_msgs/msg/String`` message on the excitation topic stamped at
        that time (what the pilot publishes when it starts).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugins = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
    if storage not in plugins:
        raise DataError(f"storage must be one of {sorted(plugins)}, got {storage!r}")
    topics = dict(DEFAULT_TOPICS if topics is None else topics)
    store = _typestore()
    msgcls = store.types[FLOAT64]
    events = []
    for k, (role, (t, v)) in enumerate(signals.items()):
        t = np.asarray(t, dtype=float)
        v = np.asarray(v, dtype=float)
        if t.shape != v.shape or t.ndim != 1:
            raise DataError(f"write_bag: role {role!r}: t shape {t.shape} != values shape {v.shape}")
        topic = topics.get(role, f"/{role}")
        stamps = int(t_origin_ns) + np.round(t * 1e9).astype(np.int64)
        events.extend((int(s), k, topic, float(x)) for s, x in zip(stamps, v))
    if excitation is not None:
        exc, t0 = excitation
        events.append((int(t_origin_ns) + int(round(float(t0) * 1e9)), -1, X.EXCITATION_TOPIC,
                       exc.to_json()))
    events.sort()
    path = Path(path)
    with Writer(path, version=9, storage_plugin=plugins[storage]) as writer:
        conns = {}
        for role in signals:
            topic = topics.get(role, f"/{role}")
            conns[topic] = writer.add_connection(topic, FLOAT64, typestore=store)
        if excitation is not None:
            conns[X.EXCITATION_TOPIC] = writer.add_connection(X.EXCITATION_TOPIC, X.STRING,
                                                              typestore=store)
        for stamp, _, topic, x in events:
            if topic == X.EXCITATION_TOPIC:
                raw = store.serialize_cdr(store.types[X.STRING](data=x), X.STRING)
            else:
                raw = store.serialize_cdr(msgcls(data=x), FLOAT64)
            writer.write(conns[topic], stamp, raw)
    return path


def write_flight_bag(path, t, mach, altitude, pitch_rate, elevator_cmd, excitation=None,
                     storage="mcap"):
    """A recorded flight as a rosbag2 on the default topics (demo and offline flights).

    Parameters
    ----------
    t : ndarray
        Sample times [s] (the bag's time stamps).
    mach, altitude, pitch_rate, elevator_cmd : ndarray
        Per-sample values (SI).
    excitation : Excitation, optional
        Written stamped at ``excitation.start_s`` (the pilot's time base is
        the flight's ``t``).
    """
    sig = uniform_signals(t, mach=mach, altitude=altitude, pitch_rate=pitch_rate,
                          elevator_cmd=elevator_cmd)
    return write_bag(path, sig, storage=storage,
                     excitation=None if excitation is None else (excitation,
                                                                 excitation.start_s))


def write_csv(path, signals, topics=None, time_column="time"):
    """Write signals (role -> (t, values)) to CSV; empty cells where a topic has no sample."""
    topics = dict(DEFAULT_TOPICS if topics is None else topics)
    roles = list(signals)
    times = sorted({float(x) for t, _ in signals.values() for x in np.asarray(t, float)})
    index = {x: i for i, x in enumerate(times)}
    table = [[repr(x)] + [""] * len(roles) for x in times]
    for j, role in enumerate(roles):
        t, v = signals[role]
        for ti, vi in zip(np.asarray(t, float), np.asarray(v, float)):
            table[index[float(ti)]][j + 1] = repr(float(vi))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([time_column] + [topics.get(r, r) for r in roles])
        w.writerows(table)
    return Path(path)


def uniform_signals(t, **values):
    """Helper: role -> (t, v) dict from a common time vector (for the writers)."""
    t = np.asarray(t, dtype=float)
    return {role: (t, np.asarray(v, dtype=float)) for role, v in values.items()}
