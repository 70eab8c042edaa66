"""rosbag2 / CSV input for validation: round trips and every error path."""

import warnings

import numpy as np
import pytest

from lpv_design.errors import DataError
from lpv_design.validation import data as D

T0 = 1_700_000_000_000_000_000   # realistic epoch time stamp origin (ns)


def _signals(n=200, dt=0.01):
    t = dt * np.arange(n)
    rng = np.random.default_rng(0)
    return D.uniform_signals(t, mach=0.6 + 1e-4 * rng.standard_normal(n),
                             altitude=4572.0 + rng.standard_normal(n),
                             pitch_rate=0.01 * np.sin(t), elevator_cmd=-0.05 + 0.01 * np.cos(t))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_round_trip(tmp_path, storage):
    sig = _signals()
    D.write_bag(tmp_path / "bag", sig, storage=storage, t_origin_ns=T0)
    fd = D.load(tmp_path / "bag")
    assert fd.n == 200 and abs(fd.dt - 0.01) < 1e-9
    for role, (t, v) in sig.items():
        np.testing.assert_array_equal(fd[role], v)
    assert fd.t[0] == 0.0 and fd.t_origin_ns == T0


def test_csv_round_trip_and_empty_cells(tmp_path):
    sig = _signals(50)
    D.write_csv(tmp_path / "d.csv", sig)
    fd = D.load(tmp_path / "d.csv")
    np.testing.assert_array_equal(fd["pitch_rate"], sig["pitch_rate"][1])
    # a topic sampled at half the rate -> empty cells -> different counts -> explicit error
    t, v = sig["mach"]
    sig2 = dict(sig, mach=(t[::2], v[::2]))
    D.write_csv(tmp_path / "e.csv", sig2)
    raw = D.read_csv(tmp_path / "e.csv")
    assert raw.signals["mach"][0].size == 25
    with pytest.raises(DataError, match="different sample counts"):
        D.align(raw)
    with pytest.warns(D.DataWarning, match="linear"):
        fd = D.align(raw, resample=0.01)
    np.testing.assert_allclose(fd["mach"], np.interp(fd.t, t[::2], v[::2]))


def test_missing_topic_names_present_topics(tmp_path):
    sig = _signals()
    del sig["altitude"]
    D.write_bag(tmp_path / "bag", sig)
    with pytest.raises(DataError, match=r"/flight/altitude.*topics present"):
        D.read_bag(tmp_path / "bag")


def test_gap_and_jitter_are_errors_unless_resampled(tmp_path):
    sig = _signals()
    t, v = sig["pitch_rate"]
    keep = np.r_[0:80, 90:200]                     # a 0.1 s gap on one topic
    gapped = {r: (tt[keep], vv[keep]) for r, (tt, vv) in sig.items()}
    D.write_bag(tmp_path / "g", gapped)
    with pytest.raises(DataError, match="gap"):
        D.load(tmp_path / "g")
    with pytest.raises(DataError, match="gap of 0.1"):
        D.load(tmp_path / "g", resample=0.01)      # never bridged (> 3 samples)
    # jitter of 30 % of a step on one topic: error without resampling
    jit = dict(sig)
    tj = t.copy()
    tj[10:] += 0.003
    jit["pitch_rate"] = (tj, v)
    D.write_bag(tmp_path / "j", jit)
    with pytest.raises(DataError, match="(not uniformly sampled|differ)"):
        D.load(tmp_path / "j")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        fd = D.load(tmp_path / "j", resample=0.01)
    assert any("resampled explicitly" in str(x.message) for x in w)
    assert fd.notes and "pitch_rate" in " ".join(fd.notes)


def test_command_is_held_not_interpolated(tmp_path):
    t = 0.02 * np.arange(20)
    u = np.arange(20.0)
    raw = D.RawRecord({"elevator_cmd": (t, u), "pitch_rate": (t, u)},
                      {"elevator_cmd": "/u", "pitch_rate": "/y"})
    with pytest.warns(D.DataWarning):
        fd = D.align(raw, resample=0.01)
    np.testing.assert_array_equal(fd["elevator_cmd"][:4], [0, 0, 1, 1])
    np.testing.assert_allclose(fd["pitch_rate"][:4], [0, 0.5, 1, 1.5])


def test_non_finite_and_non_monotonic(tmp_path):
    sig = _signals()
    t, v = sig["pitch_rate"]
    v = v.copy()
    v[5] = np.nan
    D.write_bag(tmp_path / "n", dict(sig, pitch_rate=(t, v)))
    with pytest.raises(DataError, match="non-finite"):
        D.read_bag(tmp_path / "n")
    raw = D.RawRecord({"y": (np.array([0.0, 0.02, 0.01]), np.zeros(3))}, {"y": "/y"})
    with pytest.raises(DataError, match="not strictly increasing"):
        D._check_signal("x", "/y", *raw.signals["y"])
    with pytest.raises(DataError, match="not a rosbag2 directory"):
        D.read_bag(tmp_path)


def test_excitation_travels_with_the_bag(tmp_path):
    from lpv_design.validation import excitation as X
    from sim_nodes.profiles import make_profile

    freqs = tuple(0.2 * k for k in range(1, 26))
    exc = make_profile("multisine", 0.02, 1.5, 1e6, freqs).excitation()
    assert exc.period_s == pytest.approx(5.0) and exc.signal == "/pilot/pitch_rate_cmd"
    assert make_profile("step", 0.1).excitation() is None
    assert make_profile("multisine", 0.1, 0.0, 10.0, (0.2, 0.2 * 2 ** 0.5)).excitation() is None
    N, bins = exc.lines(0.01)
    assert N == 500 and bins.tolist() == list(range(1, 26))
    sig = _signals(400)
    D.write_bag(tmp_path / "bag", sig, t_origin_ns=T0, excitation=(exc, 1.5))
    got, stamp = D.read_excitation(tmp_path / "bag")
    assert got == exc and stamp == T0 + 1_500_000_000
    D.write_bag(tmp_path / "plain", sig)
    assert D.read_excitation(tmp_path / "plain") is None
    assert D.load(tmp_path / "bag").n == 400          # the extra topic does not disturb reading
    # malformed messages name the field
    for patch, field in (({"format": "x"}, "format"), ({"period_s": -1.0}, "period_s"),
                         ({"frequencies_hz": [0.3]}, "frequencies_hz"),
                         ({"kind": "chirp"}, "kind")):
        with pytest.raises(DataError, match=field):
            X.from_dict({**exc.to_dict(), **patch}, "test")
    with pytest.raises(DataError, match="not valid JSON"):
        X.from_json("{", "test")
    with pytest.raises(DataError, match="Nyquist"):
        exc.lines(0.1)
    with pytest.raises(DataError, match="whole number"):
        exc.lines(0.003)
    assert X.common_period([0.5, 0.75]) == pytest.approx(4.0)


def test_period_detection_tolerates_closed_loop_and_says_what_it_found():
    from lpv_design.validation.frequency import multisine
    from lpv_design.validation.offline import detect_period

    rng = np.random.default_rng(1)
    x = multisine(500, 0.01, np.arange(1, 26), 1.0, n_periods=8)
    # the fed-back, non-periodic part of a closed-loop command: correlation ~0.98 (< 0.995)
    u = x + 0.12 * np.convolve(rng.standard_normal(x.size), np.ones(5) / 5, "same")
    c = np.corrcoef(u[:-500], u[500:])[0, 1]
    assert 0.95 < c < 0.995
    assert detect_period(u, 0.01) == 500
    with pytest.raises(DataError, match=r"best correlations .* at lag \d+ \(.* s\)"):
        detect_period(rng.standard_normal(3000), 0.01)
