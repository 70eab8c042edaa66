"""Scheduling-rate monitor (lpv_ros/rate_monitor.py): estimator accuracy and rate-bound parsing."""

import numpy as np
import pytest
from scipy import signal

from _ros_fixtures import pi_lft
from lpv_design.bank import write_bank
from lpv_design.errors import ModelFileError
from lpv_design.io import write_lft
from lpv_ros.bank_runtime import make_runtime
from lpv_ros.rate_monitor import FilteredRate, RateMonitor, parse_rate_bounds, runtime_rate_bounds

BOUNDS = {"mach": {"per_s": 0.1, "units": "1/s", "normalised_per_s": 0.5},
          "altitude": {"per_s": 250.0, "units": "m/s", "normalised_per_s": 0.082}}
UNITS = {"mach": "1", "altitude": "m"}


def test_ramp_is_estimated_exactly_at_irregular_sample_times():
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.002, 0.03, 2000))
    f = FilteredRate(0.5)
    est = [f.update(tk, 3.0 + 0.07 * tk) for tk in t]
    # ramp-invariant: exactly the continuous filter's response r (1 - exp(-(t - t0) / tau)),
    # whatever the sample spacing
    exact = 0.07 * (1.0 - np.exp(-(t - t[0]) / 0.5))
    assert np.max(np.abs(np.array(est) - exact)) < 1e-12


def test_filtered_derivative_matches_an_independent_lsim_of_s_over_tau_s_plus_1():
    tau, dt = 0.8, 0.01
    t = np.arange(0.0, 20.0, dt)
    x = 0.6 + 0.05 * np.sin(0.7 * t) + 0.01 * t ** 1.5
    f = FilteredRate(tau)
    est = np.array([f.update(tk, xk) for tk, xk in zip(t, x)])
    # scipy: s / (tau s + 1) applied to x with a first-order hold (linear between samples)
    sys = signal.lti([1.0, 0.0], [tau, 1.0])
    _, ref, _ = signal.lsim(sys, x - x[0], t, interp=True)
    assert np.max(np.abs(est - ref)) < 1e-6 * np.max(np.abs(ref))


def test_non_increasing_stamps_are_skipped_and_spanned_by_the_next_sample():
    f = FilteredRate(1.0)
    f.update(0.0, 0.0)
    f.update(0.01, 0.001)
    r = f.rate
    assert f.update(0.01, 0.5) == r          # same stamp: skipped
    g = FilteredRate(1.0)
    g.update(0.0, 0.0)
    g.update(0.01, 0.001)
    assert f.update(0.02, 0.002) == g.update(0.02, 0.002)
    with pytest.raises(ValueError, match="tau"):
        FilteredRate(0.0)


def test_monitor_flags_only_bounded_parameters_beyond_their_bound():
    m = RateMonitor({"mach": 0.1}, tau=0.1, units=UNITS)
    warnings = [m.update("mach", k * 0.01, 0.5 + 0.2 * k * 0.01) for k in range(200)]
    assert warnings[-1] is not None and "mach rate" in warnings[-1] and "0.1" in warnings[-1]
    assert m.exceeded_samples > 0
    assert all(m.update("altitude", k * 0.01, 400.0 * k * 0.01) is None for k in range(200))
    vals = dict(m.values())
    assert float(vals["mach_rate_per_s"]) == pytest.approx(0.2, rel=1e-6)
    assert float(vals["altitude_rate_per_s"]) == pytest.approx(400.0, rel=1e-6)
    assert vals["altitude_rate_per_s_bound"] == "none" and float(vals["mach_rate_per_s_bound"]) == 0.1
    assert vals["mach_rate_units"] == "1/s" and vals["altitude_rate_units"] == "m/s"


def test_monitor_and_bounds_work_per_block_name_in_the_blocks_units():
    units = {"M": "1", "h": "ft"}
    bounds = parse_rate_bounds({"M": {"per_s": 0.1, "units": "1/s"},
                                "h": {"per_s": 820.0, "units": "ft/s"}}, units, "k.yaml")
    assert bounds == {"M": 0.1, "h": 820.0}
    m = RateMonitor(bounds, tau=0.1, units=units)
    warn = [m.update("h", k * 0.01, 1000.0 * k * 0.01) for k in range(200)]
    assert warn[-1] is not None and "h rate" in warn[-1] and "ft/s" in warn[-1]
    vals = dict(m.values())
    assert float(vals["h_rate_per_s"]) == pytest.approx(1000.0, rel=1e-6)
    assert vals["h_rate_units"] == "ft/s" and float(vals["h_rate_per_s_bound"]) == 820.0
    with pytest.raises(ModelFileError, match=r"meta\.rate_bounds\.h\.units.*'ft'.*ft/s"):
        parse_rate_bounds({"h": {"per_s": 250.0, "units": "m/s"}}, units, "k.yaml")


def test_parse_rate_bounds_formats_and_errors():
    assert parse_rate_bounds(BOUNDS, UNITS) == {"mach": 0.1, "altitude": 250.0}
    assert parse_rate_bounds(None, UNITS) == {}
    assert parse_rate_bounds({"mach": {"per_s": None, "units": "1/s"},
                              "altitude": {"per_s": 250.0, "units": "m/s"}},
                             UNITS) == {"altitude": 250.0}
    for bad, field in (([1], "meta.rate_bounds'"), ({"mach": 0.1}, "meta.rate_bounds.mach'"),
                       ({"mach": {"per_s": -1.0}}, "meta.rate_bounds.mach.per_s"),
                       ({"mach": {"per_s": "fast"}}, "meta.rate_bounds.mach.per_s"),
                       ({"altitude": {"per_s": 80.0, "units": "ft/s"}},
                        "meta.rate_bounds.altitude.units")):
        with pytest.raises(ModelFileError, match=field.replace(".", r"\.")) as e:
            parse_rate_bounds(bad, UNITS, "k.yaml")
        assert "k.yaml" in str(e.value)


def test_runtime_rate_bounds_of_a_controller_and_a_bank(tmp_path):
    plain = write_lft(tmp_path / "plain.yaml", pi_lft(), kind="controller", name="pi")
    rb = write_lft(tmp_path / "rb.yaml", pi_lft(), kind="controller", name="pi_rb",
                   meta={"rate_bounds": BOUNDS})
    tight = write_lft(tmp_path / "tight.yaml", pi_lft(), kind="controller", name="pi_t",
                      meta={"rate_bounds": {"mach": {"per_s": 0.05, "units": "1/s"},
                                            "altitude": {"per_s": None, "units": "m/s"}}})
    assert runtime_rate_bounds(make_runtime(plain, 0.01)) == {}
    assert runtime_rate_bounds(make_runtime(rb, 0.01)) == {"mach": 0.1, "altitude": 250.0}
    bank = write_bank(tmp_path / "bank.yaml", [("a", rb), ("b", tight)])
    assert runtime_rate_bounds(make_runtime(bank, 0.01)) == {"mach": 0.05, "altitude": 250.0}
    bank2 = write_bank(tmp_path / "bank2.yaml", [("a", rb), ("b", tight)],
                       meta={"rate_bounds": {"mach": {"per_s": 0.2, "units": "1/s"}}})
    assert runtime_rate_bounds(make_runtime(bank2, 0.01)) == {"mach": 0.2}
