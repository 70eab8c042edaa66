"""Weight design: per-frequency minimality, over-bounding fit, weights file."""

import numpy as np
import pytest

from lpv_design.errors import ModelFileError
from lpv_design.problems import validation_cases as cases
from lpv_design.validation import frequency as F
from lpv_design.validation import weights as Wt

SCHED = {"mach": cases.MACH0, "altitude": cases.ALT0_M}


@pytest.fixture(scope="module")
def setup():
    fm = F.frozen_model(cases.f16_uncertain_model(), SCHED)
    runs = []
    for seed, d in [(1, 0.2), (2, 0.12), (3, -0.15)]:
        rec = cases.synthetic_record({"elevator_eff": d}, seed=seed, n_periods=5)
        runs.append(F.frequency_data(rec["u"], rec["y"], rec["dt"], rec["period"], 1))
    return fm, runs, Wt.minimal_weights(fm, runs)


def test_minimal_weights_are_minimal_and_sufficient(setup):
    fm, runs, mw = setup
    assert mw.w_delta.max() < 0.25 and mw.w_delta.max() > 0.15    # ~ the largest |delta| = 0.2
    for fd, req in zip(runs, mw.per_run):
        wn = Wt._noise_bound(fd, mw.coverage_alpha, mw.noise_gain)
        g = F.gamma_full_block(F.build_forms(fm, fd, req, wn)).gamma
        assert np.all(g <= 1 + 1e-5)
        tight = req > 0
        g2 = F.gamma_full_block(F.build_forms(fm, fd, req * (1 - 1e-3), wn)).gamma
        assert np.all(g2[tight] > 1.0)


def test_fit_overbounds_and_recovers_known_shape(setup):
    om = np.geomspace(0.1, 100, 60)
    true = Wt.FittedWeight(0.05, (2.0,), (40.0,))
    w, stats = Wt.fit_overbound(om, true.magnitude(om), order=1)
    assert stats["min_over_db"] >= -1e-9 and stats["max_over_db"] < 0.05
    assert w.zeros[0] == pytest.approx(2.0, rel=0.02) and w.poles[0] == pytest.approx(40.0, rel=0.02)
    fm, runs, mw = setup
    for order in (0, 1, 2):
        w, stats = Wt.fit_overbound(mw.omega, mw.w_delta, order=order)
        assert np.all(w.magnitude(mw.omega) >= mw.w_delta * (1 - 1e-12))
        assert all(p > 0 for p in w.poles) and all(z > 0 for z in w.zeros)


def test_weights_file_round_trip_and_fitted_weights_validate(setup, tmp_path):
    fm, runs, mw = setup
    w, stats = Wt.fit_overbound(mw.omega, mw.w_delta, order=1)
    p = Wt.write_weights(tmp_path / "w.yaml", w, mw, ["elevator_eff", "m_alpha"], fit_stats=stats)
    wf = Wt.read_weights(p)
    np.testing.assert_allclose(wf.delta_weight(mw.omega), w.magnitude(mw.omega), rtol=1e-12)
    num, den = w.tf()
    s = 1j * mw.omega
    np.testing.assert_allclose(np.abs(np.polyval(num, s) / np.polyval(den, s)),
                               w.magnitude(mw.omega), rtol=1e-10)
    for fd in runs:
        res = F.validate(fm, fd, wdelta=wf.delta_weight(fd.omega), wnoise=wf.noise_bound(fd))
        assert not res.invalidated
    text = p.read_text().replace("poles: [-", "poles: [")
    (tmp_path / "bad.yaml").write_text(text)
    with pytest.raises(ModelFileError, match="left half"):
        Wt.read_weights(tmp_path / "bad.yaml")
    with pytest.raises(ModelFileError, match="format"):
        (tmp_path / "f.yaml").write_text("format: x\n")
        Wt.read_weights(tmp_path / "f.yaml")
