"""Uncertain F-16 short-period model and synthetic data for the validation test cases.

The paper F-16 LPV model (:func:`lpv_design.problems.f16_pitch.paper_lpv_model`)
with two normalised real uncertainty blocks added:

``elevator_eff``
    elevator effectiveness: ``Z_de, M_de -> (1 + delta) Z_de, M_de`` (input
    multiplicative; ``delta = 0.2`` is a +20 % perturbation).
``m_alpha``
    pitch stiffness: ``q_dot += delta * |M_alpha(M0, h0)| * alpha`` (additive,
    ``delta = 1`` is 100 % of the value at the design point).

Output: pitch rate ``q`` [rad/s]; input: elevator [rad]. Data come from the
same model closed at chosen ``delta`` (or altered), simulated exactly with a
zero-order-hold input at ``dt``, plus seeded white measurement noise.
"""

from __future__ import annotations

import functools

import numpy as np

from lpv_design.discretize import zoh
from lpv_design.lft import Block, LFTSystem, Signal
from lpv_design.models.f16 import F16Model, STATE_NAMES
from lpv_design.models.f16_sim import F16Plant
from lpv_design.models.f16_trim import linearize, trim_level
from lpv_design.problems import f16_pitch
from lpv_design.validation import frequency as F
from lpv_design.validation.data import uniform_signals, write_bag
from lpv_design.validation.frequency import multisine

#: design point of the test cases
MACH0 = 0.6
ALT0_M = 15000.0 * f16_pitch.FT


def f16_uncertain_model(m_alpha_scale=None):
    """Paper F-16 LPV model (output q) with ``elevator_eff`` and ``m_alpha`` blocks.

    Returns
    -------
    LFTSystem
        Blocks ``mach, altitude`` (scheduling), ``elevator_eff, m_alpha``
        (real_scalar, normalised); input ``elevator`` [rad]; output ``q`` [rad/s].
    """
    base = f16_pitch.paper_lpv_model()
    if m_alpha_scale is None:
        m_alpha_scale = abs(f16_pitch.paper_coefficients(MACH0, 15000.0)["M_alpha"])
    n = base.nstates
    nbi, nbo = base.n_block_in, base.n_block_out
    B, C, D = base.B, base.C, base.D
    iq = list(base.states).index("q")
    ia = list(base.states).index("alpha")
    yq = [s.name for s in base.outputs].index("q")
    Bb, Bu = B[:, :nbi], B[:, nbi:nbi + 1]
    Cb, Cy = C[:nbo], C[nbo + yq:nbo + yq + 1]
    Dbb, Dbu = D[:nbo, :nbi], D[:nbo, nbi:nbi + 1]
    Dyb, Dyu = D[nbo + yq:nbo + yq + 1, :nbi], D[nbo + yq:nbo + yq + 1, nbi:nbi + 1]
    ea = np.zeros((n, 1))
    ea[iq, 0] = m_alpha_scale
    nB = np.hstack([Bb, Bu, ea, Bu])
    ca = np.zeros((1, n))
    ca[0, ia] = 1.0
    nC = np.vstack([Cb, np.zeros((1, n)), ca, Cy])
    z = np.zeros
    nD = np.block([
        [Dbb, Dbu, z((nbo, 1)), Dbu],
        [z((1, nbi)), z((1, 1)), z((1, 1)), np.ones((1, 1))],
        [z((1, nbi)), z((1, 1)), z((1, 1)), z((1, 1))],
        [Dyb, Dyu, z((1, 1)), Dyu],
    ])
    blocks = tuple(base.blocks) + (Block.uncertainty("elevator_eff", "real_scalar"),
                                   Block.uncertainty("m_alpha", "real_scalar"))
    return LFTSystem(base.A, nB, nC, nD, blocks, base.inputs, (Signal("q", "rad/s"),),
                     base.states, base.dt)


def simulate_lti(A, B, C, D, u, dt, x0=None):
    """Exact response of a continuous LTI system to a sample-and-hold input.

    Parameters
    ----------
    A, B, C, D : ndarray
    u : ndarray, shape (n,) or (n, nu)
    dt : float
        Sample time [s].

    Returns
    -------
    ndarray, shape (n, ny)
    """
    u = np.asarray(u, float)
    u = u[:, None] if u.ndim == 1 else u
    Ad, Bd = zoh(np.asarray(A, float), np.asarray(B, float), dt)
    x = np.zeros(A.shape[0]) if x0 is None else np.asarray(x0, float)
    y = np.empty((u.shape[0], C.shape[0]))
    for k in range(u.shape[0]):
        y[k] = C @ x + D @ u[k]
        x = Ad @ x + Bd @ u[k]
    return y


def true_plant(delta=None, schedule=None, model=None):
    """``(A, B, C, D)`` of the model closed at ``delta`` (dict block -> value) and the schedule."""
    model = f16_uncertain_model() if model is None else model
    schedule = {"mach": MACH0, "altitude": ALT0_M} if schedule is None else schedule
    values = dict(schedule)
    for b in model.uncertainty_blocks:
        values[b.name] = (delta or {}).get(b.name, 0.0)
    sys = model.close(values)
    return sys.A, sys.B, sys.C, sys.D


def synthetic_record(delta=None, *, dt=0.01, period=1000, n_periods=6, bins=None,
                     amplitude=np.deg2rad(1.0), noise_std=2e-4, seed=1, alter=None,
                     model=None):
    """Multisine experiment on the (perturbed / altered) model at the design point.

    Parameters
    ----------
    delta : dict block -> normalised value
        True perturbation (e.g. ``{"elevator_eff": 0.2}``).
    dt : float
        Sample time [s].
    period, n_periods : int
        Multisine period [samples] and number of periods.
    bins : sequence of int
        Excited bins; default 1..60 (0.63..38 rad/s at the defaults).
    amplitude : float
        Elevator multisine amplitude [rad].
    noise_std : float
        White measurement-noise std on q [rad/s].
    alter : callable (A, B, C, D) -> (A, B, C, D), optional
        Dynamics change not representable by the model ("wrong model" cases).

    Returns
    -------
    dict
        ``t [s], u [rad], y [rad/s], y_clean, dt, period, noise_std``.
    """
    bins = np.arange(1, 61) if bins is None else np.asarray(bins)

    u = multisine(period, dt, bins, amplitude, seed=seed, n_periods=n_periods)
    A, B, C, D = true_plant(delta, model=model)
    if alter is not None:
        A, B, C, D = alter(A, B, C, D)
    y_clean = simulate_lti(A, B, C, D, u, dt)[:, 0]
    rng = np.random.default_rng(seed + 1000)
    y = y_clean + noise_std * rng.standard_normal(y_clean.size)
    t = dt * np.arange(u.size)
    return {"t": t, "u": u, "y": y, "y_clean": y_clean, "dt": dt, "period": period,
            "noise_std": noise_std}


def bin_noise_std(noise_std, period, n_periods):
    """Std of one period-averaged DFT coefficient of white noise (1/N scaling)."""
    return noise_std / np.sqrt(period * n_periods)


# ---------------------------------------------------------------------------
# Table V-1 style test cases
# ---------------------------------------------------------------------------
def _times_mq(factor):
    def alter(A, B, C, D):
        A = A.copy()
        A[1, 1] *= factor          # states (alpha, q): M_q entry
        return A, B, C, D
    alter.__name__ = f"M_q x {factor}"
    return alter


def _actuator_lag(pole=20.2):
    def alter(A, B, C, D):
        n = A.shape[0]
        A2 = np.zeros((n + 1, n + 1))
        A2[:n, :n] = A
        A2[:n, n:] = B
        A2[n, n] = -pole
        B2 = np.zeros((n + 1, B.shape[1]))
        B2[n, 0] = pole
        return A2, B2, np.hstack([C, D]), np.zeros_like(D)
    alter.__name__ = f"unmodelled actuator {pole}/(s+{pole})"
    return alter


TRUE_DELTA = {"elevator_eff": 0.2}

#: Test cases in the spirit of paper 2 Table V-1. ``gain``: noise bound =
#: gain x coverage factor x estimated per-bin noise std ("noise gain range
#: [0, gain]"); ``bound``: |W_Delta| (Delta bound) for every block.
CASES = (
    dict(id="1", data="+20 % elevator effectiveness", delta=TRUE_DELTA, alter=None, gain=2.0,
         structure="full", bound=0.0, expect=True,
         why="perturbation outside the set (bound 0: nominal model only)"),
    dict(id="2", data="+20 % elevator effectiveness", delta=TRUE_DELTA, alter=None, gain=1.0,
         structure="full", bound=1.0, expect=False, why="true perturbation inside the set"),
    dict(id="3", data="+20 % elevator effectiveness", delta=TRUE_DELTA, alter=None, gain=2.0,
         structure="full", bound=0.2, expect=False, why="true perturbation on the boundary"),
    dict(id="4", data="+20 % elevator effectiveness", delta=TRUE_DELTA, alter=None, gain=2.0,
         structure="structured", bound=1.0, expect=False, why="true perturbation inside the set"),
    dict(id="5", data="+20 % elevator effectiveness", delta=TRUE_DELTA, alter=None, gain=2.0,
         structure="structured", bound=0.2, expect=False, why="true perturbation on the boundary"),
    dict(id="W1", data="+50 % elevator effectiveness", delta={"elevator_eff": 0.5}, alter=None,
         gain=2.0, structure="structured", bound=0.2, expect=True,
         why="perturbation outside the set"),
    dict(id="W2", data="+50 % elevator effectiveness", delta={"elevator_eff": 0.5}, alter=None,
         gain=2.0, structure="full", bound=0.2, expect=True, why="perturbation outside the set"),
    dict(id="W3", data="+20 % elevator eff., M_q x 3", delta=TRUE_DELTA, alter=_times_mq(3.0),
         gain=2.0, structure="full", bound=0.2, expect=True, why="altered dynamics"),
    dict(id="W4", data="+20 % elevator eff., actuator lag", delta=TRUE_DELTA,
         alter=_actuator_lag(), gain=2.0, structure="full", bound=0.2, expect=True,
         why="altered dynamics (unmodelled actuator)"),
    dict(id="W5", data="nominal plant", delta={}, alter=None, gain=0.2, structure="full",
         bound=0.0, expect=True, why="inconsistent noise bound (0.2 x coverage)"),
    dict(id="C5", data="nominal plant", delta={}, alter=None, gain=1.0, structure="full",
         bound=0.0, expect=False, why="control for W5: consistent noise bound"),
)


def run_case(case, noise_std=2e-4, seed=1, alpha=1e-3):
    """Run one case; returns (FrequencyValidation, FrequencyData)."""
    model = f16_uncertain_model()
    fm = F.frozen_model(model, {"mach": MACH0, "altitude": ALT0_M})
    rec = synthetic_record(case["delta"], noise_std=noise_std, alter=case["alter"], seed=seed)
    fd = F.frequency_data(rec["u"], rec["y"], rec["dt"], rec["period"], n_transient=1)
    ww = case["gain"] * F.noise_coverage(fd.omega.size, alpha) * F.smooth_sigma(fd.sigma_Y)
    res = F.validate(fm, fd, wdelta=case["bound"], wnoise=ww, structure=case["structure"])
    return res, fd


def simulate_ltv(model, schedule, delta, u, dt):
    """Response of the model with measured time-varying scheduling (frozen ZOH per sample).

    Parameters
    ----------
    model : LFTSystem
    schedule : dict name -> ndarray (T,)
        Physical scheduling values per sample.
    delta : dict block -> normalised value (true perturbation)
    u : ndarray (T,)
    dt : float

    Returns
    -------
    ndarray (T, ny)
    """
    u = np.asarray(u, float)
    u = u[:, None] if u.ndim == 1 else u
    T = u.shape[0]
    cache = {}
    x = None
    y = []
    for t in range(T):
        key = tuple(round(float(schedule[k][t]), 9) for k in sorted(schedule))
        if key not in cache:
            vals = {k: schedule[k][t] for k in schedule}
            for b in model.uncertainty_blocks:
                vals[b.name] = (delta or {}).get(b.name, 0.0)
            sys = model.close(vals)
            Ad, Bd = zoh(np.asarray(sys.A, float), np.asarray(sys.B, float), dt)
            cache[key] = (Ad, Bd, np.asarray(sys.C, float), np.asarray(sys.D, float))
        Ad, Bd, C, D = cache[key]
        if x is None:
            x = np.zeros(Ad.shape[0])
        y.append(C @ x + D @ u[t])
        x = Ad @ x + Bd @ u[t]
    return np.asarray(y)


def write_run_bag(path, delta=None, *, seed=1, storage="mcap", alter=None, n_periods=6,
                  elevator_trim=-0.05, **kwargs):
    """Write a synthetic steady-flight multisine run as a rosbag2 (the topics of docs/nodes.md).

    Mach and altitude carry small sensor noise around the design point; the
    elevator command is trim + multisine; pitch rate from
    :func:`synthetic_record`. Returns the record dict.
    """
    rec = synthetic_record(delta, seed=seed, alter=alter, n_periods=n_periods, **kwargs)
    rng = np.random.default_rng(seed + 7)
    n = rec["t"].size
    sig = uniform_signals(rec["t"], mach=MACH0 + 2e-4 * rng.standard_normal(n),
                          altitude=ALT0_M + 1.0 * rng.standard_normal(n),
                          pitch_rate=rec["y"], elevator_cmd=elevator_trim + rec["u"])
    write_bag(path, sig, storage=storage, t_origin_ns=1_765_000_000_000_000_000)
    return rec


# ---------------------------------------------------------------------------
# cases on data from the nonlinear F-16 plant (lpv_design.models.f16_sim)
# ---------------------------------------------------------------------------
def nonlinear_record(effectiveness=1.2, *, mach=0.6, altitude_m=ALT0_M, dt=0.01, period=1000,
                     n_periods=6, bins=None, amplitude=np.deg2rad(0.5), noise_std=2e-4, seed=1):
    """Multisine run of the nonlinear F-16 (RK4, 20.2 rad/s actuator with limits) from trim.

    The commanded deviation from trim is multiplied by ``effectiveness``
    (1.2 = +20 % elevator effectiveness, applied at the actuator input).
    Sample k: command ``c_k`` (held for the step), measurement ``q_k`` taken
    before the step, plus seeded white noise.

    Returns
    -------
    dict
        ``t, u`` (command deviation, rad), ``y`` (q, rad/s), ``mach``, ``altitude``,
        ``elevator_trim``, ``trim`` (TrimPoint), ``dt``, ``period``.
    """
    bins = np.arange(1, 61) if bins is None else np.asarray(bins)

    m = multisine(period, dt, bins, amplitude, seed=seed, n_periods=n_periods)
    plant, tp = F16Plant.trimmed(mach, altitude_m, dt=dt)
    n = m.size
    q = np.empty(n)
    ma = np.empty(n)
    h = np.empty(n)
    for k in range(n):
        q[k] = plant.x[3]
        ma[k] = plant.mach
        h[k] = plant.altitude_m
        plant.step(tp.elevator_rad + effectiveness * m[k])
    rng = np.random.default_rng(seed + 1000)
    return {"t": dt * np.arange(n), "u": m, "y": q + noise_std * rng.standard_normal(n),
            "mach": ma, "altitude": h, "elevator_trim": tp.elevator_rad, "trim": tp, "dt": dt,
            "period": period}


@functools.lru_cache(maxsize=16)
def _f16_linearisation(mach, altitude_m):
    """(A, B_elevator) of the nonlinear F-16 trimmed in level flight (cached per condition)."""
    model = F16Model(0.30)
    lin = linearize(model, trim_level(model, mach=mach, altitude_m=altitude_m))
    A = np.asarray(lin.A)
    B = np.asarray(lin.B)[:, [lin.input_index["elevator"]]]
    A.flags.writeable = False
    B.flags.writeable = False
    return A, B


def scale_short_period(A, factor):
    """``A`` with its short-period eigenvalue pair scaled by ``factor`` (same damping ratio).

    The short period is the complex pair with the largest imaginary part;
    eigenvectors and the other modes are kept
    (``A' = A + V (Lambda' - Lambda) V^-1``, real for a conjugate pair).
    """
    A = np.asarray(A, float)
    lam, V = np.linalg.eig(A)
    k = int(np.argmax(np.abs(lam.imag)))
    if lam[k].imag == 0:
        raise ValueError("no oscillatory mode to scale")
    pair = [k, int(np.argmin(np.abs(lam - np.conj(lam[k]))))]
    d = np.zeros_like(lam)
    d[pair] = (factor - 1.0) * lam[pair]
    out = A + (V @ np.diag(d) @ np.linalg.inv(V))
    return np.real_if_close(out, tol=1e6).real


def with_input_change(model, effectiveness=1.0, delay=0):
    """Discrete LFT with its physical input scaled by ``effectiveness`` and delayed ``delay`` samples.

    The block channels are untouched, so an input-multiplicative block
    stays ``G_new (1 + delta)`` with ``G_new = effectiveness z^-delay G``
    (wrong-model cases: a control power or a transport delay the plant does
    not have).
    """
    nxi = model.n_block_in
    A, B, C, D = (np.asarray(x, float).copy() for x in (model.A, model.B, model.C, model.D))
    B[:, nxi:] *= effectiveness
    D[:, nxi:] *= effectiveness
    if delay:
        if model.dt is None or model.ninputs != 1:
            raise ValueError("input delay needs a discrete model with one physical input")
        n, d = A.shape[0], int(delay)
        bu, du = B[:, nxi:].copy(), D[:, nxi:].copy()
        A2 = np.zeros((n + d, n + d))
        A2[:n, :n] = A
        A2[:n, n + d - 1] = bu[:, 0]                 # the delayed input drives the plant
        A2[n + 1:, n:n + d - 1] = np.eye(d - 1)      # shift register
        B2 = np.zeros((n + d, B.shape[1]))
        B2[:n, :nxi] = B[:, :nxi]
        B2[n, nxi] = 1.0
        C2 = np.hstack([C, np.zeros((C.shape[0], d))])
        C2[:, n + d - 1] = du[:, 0]
        D2 = D.copy()
        D2[:, nxi:] = 0.0
        A, B, C, D = A2, B2, C2, D2
        states = tuple(model.states) + tuple(f"delay{i + 1}" for i in range(d))
    else:
        states = tuple(model.states)
    return LFTSystem(A, B, C, D, model.blocks, model.inputs, model.outputs, states, model.dt)


def linearised_f16_model(mach=0.6, altitude_m=ALT0_M, dt=0.01, airframe=None,
                         sensor_corner=None, block=("elevator_eff", "real_scalar"),
                         short_period_scale=1.0):
    """Discrete LFT of the linearised nonlinear F-16 + actuator, with ``elevator_eff``.

    Matches the simulation's sampling: airframe ZOH-discretised with the
    actuator deflection held over each step; actuator
    ``d_{k+1} = a d_k + (1 - a) c_k`` with ``a = exp(-20.2 dt)``;
    ``y_k = q_k``. The block ``elevator_eff`` multiplies the command
    deviation (input multiplicative, normalised: delta = 0.2 is +20 %).

    Parameters
    ----------
    airframe : (A, B_de) continuous, optional
        Replace the linearisation (e.g. by another model: "wrong model" cases).
    sensor_corner : float, optional
        Pitch-rate gyro filter corner [rad/s] as stepped by
        :class:`lpv_design.models.sensors.FirstOrderSensor`:
        ``s_{k+1} = s_k + g (q_{k+1} - s_k)``, ``g = 1 - exp(-corner dt)``,
        ``y_k = s_k`` (``plant_node``'s default is 100 rad/s). ``None``: no filter.
    block : (name, kind)
        The input-multiplicative uncertainty block: a real effectiveness
        (default) or e.g. ``("input_unc", "complex_scalar")``, the design's
        complex input-multiplicative uncertainty.
    short_period_scale : float
        Scales the airframe's short-period eigenvalues
        (:func:`scale_short_period`; wrong-model cases).
    """
    if airframe is None:
        A, B = _f16_linearisation(float(mach), float(altitude_m))
        iq = STATE_NAMES.index("q")
        states = list(STATE_NAMES)
    else:
        A, B = (np.asarray(a, float) for a in airframe)
        iq = 1
        states = [f"s{i}" for i in range(A.shape[0])]
    if short_period_scale != 1.0:
        A = scale_short_period(A, short_period_scale)
    n = A.shape[0]
    Ad, Bd = zoh(A, B, dt)
    a = float(np.exp(-20.2 * dt))
    nA = np.zeros((n + 1, n + 1))
    nA[:n, :n] = Ad
    nA[:n, n:] = Bd
    nA[n, n] = a
    nB = np.zeros((n + 1, 2))
    nB[n, :] = 1 - a
    nC = np.zeros((2, n + 1))
    nC[1, iq] = 1.0
    nD = np.array([[0.0, 1.0], [0.0, 0.0]])
    names = tuple(states) + ("elevator_deflection",)
    if sensor_corner is not None:
        g = -float(np.expm1(-sensor_corner * dt))
        # s_{k+1} = (1 - g) s_k + g q_{k+1},  q_{k+1} = Cq (A x_k + B u_k)
        cq = nC[1]
        m = n + 1
        A2 = np.zeros((m + 1, m + 1))
        A2[:m, :m] = nA
        A2[m, :m] = g * cq @ nA
        A2[m, m] = 1 - g
        B2 = np.vstack([nB, g * cq @ nB])
        C2 = np.zeros((2, m + 1))
        C2[1, m] = 1.0
        nA, nB, nC = A2, B2, C2
        names = names + ("gyro",)
    return LFTSystem(nA, nB, nC, nD, (Block.uncertainty(*block),),
                     (Signal("elevator", "rad"),), (Signal("q", "rad/s"),), names, dt)


def paper_airframe(mach=0.6, altitude_ft=15000.0):
    """(A, B) of the paper's short-period polynomial model (states alpha, q)."""
    A, B, _, _ = f16_pitch.short_period_matrices(f16_pitch.paper_coefficients(mach, altitude_ft))
    return A, B


#: Cases on nonlinear-plant data (F-16 RK4 + actuator at M 0.6, 4572 m). ``eff``: elevator
#: effectiveness of the data; ``model``: "lin" = linearisation of the nonlinear plant,
#: "paper" = paper short-period polynomials (a different airframe model).
NL_CASES = (
    dict(id="N1", data="nonlinear, +20 % elevator eff.", eff=1.2, model="lin", gain=2.0,
         bound=0.2, expect=False, why="true perturbation on the boundary"),
    dict(id="N2", data="nonlinear, +20 % elevator eff.", eff=1.2, model="lin", gain=2.0,
         bound=0.0, expect=True, why="perturbation outside the set"),
    dict(id="N3", data="nonlinear, +20 % elevator eff.", eff=1.2, model="lin", gain=2.0,
         bound=0.15, expect=True, why="perturbation outside the set (15 % < 20 %)"),
    dict(id="N4", data="nonlinear, +20 % elevator eff.", eff=1.2, model="paper", gain=2.0,
         bound=0.2, expect=True, why="altered dynamics (paper polynomial airframe)"),
    dict(id="N5", data="nonlinear, nominal", eff=1.0, model="lin", gain=1.0, bound=0.0,
         expect=False, why="nominal plant, linearised model, consistent noise bound"),
    dict(id="N6", data="nonlinear, nominal", eff=1.0, model="lin", gain=0.2, bound=0.0,
         expect=True, why="inconsistent noise bound"),
)


def run_nl_case(case, records=None, alpha=1e-3):
    """Run one nonlinear-plant case (``records``: cache dict eff -> FrequencyData)."""
    records = {} if records is None else records
    if case["eff"] not in records:
        rec = nonlinear_record(case["eff"])
        records[case["eff"]] = F.frequency_data(rec["u"], rec["y"], rec["dt"], rec["period"], 1)
    fd = records[case["eff"]]
    airframe = paper_airframe() if case["model"] == "paper" else None
    fm = F.frozen_model(linearised_f16_model(airframe=airframe), {})
    ww = case["gain"] * F.noise_coverage(fd.omega.size, alpha) * F.smooth_sigma(fd.sigma_Y)
    return F.validate(fm, fd, wdelta=case["bound"], wnoise=ww), fd


def paper_lpv_sim_steps(mach, altitude, dt=0.01, actuator=20.2, sensor_corner=100.0):
    """Per-sample discrete models matching ``PlantSim(model="f16_paper_lpv")`` exactly.

    ``x_{k+1} = Phi(M_k, h_k) x_k + Gamma(M_k, h_k) d_k`` (paper LPV airframe
    ZOH-stepped with the deflection held), ``d_{k+1} = a d_k + (1 - a) c_k``
    (actuator), ``s_{k+1} = s_k + g (q_{k+1} - s_k)`` (gyro), ``y_k = s_k``;
    block ``elevator_eff`` multiplies the command ``c_k`` (lpv trim "zero").

    Parameters
    ----------
    mach, altitude : ndarray (T,)
        Measured scheduling per sample (Mach, m).

    Returns
    -------
    list of (Ad, Bd, C, D, n_xi=1, n_eta=1)
    """
    lpv = f16_pitch.paper_lpv_model()
    a = float(np.exp(-actuator * dt))
    g = -float(np.expm1(-sensor_corner * dt))
    cache = {}
    out = []
    for m, h in zip(np.asarray(mach, float), np.asarray(altitude, float)):
        key = (float(m), float(h))
        if key not in cache:
            sys = lpv.close({"mach": m, "altitude": h})
            Phi, Gam = zoh(np.asarray(sys.A, float), np.asarray(sys.B, float), dt)
            iq = list(sys.states).index("q") if sys.states else 1
            A = np.zeros((4, 4))
            A[:2, :2] = Phi
            A[:2, 2] = Gam[:, 0]
            A[2, 2] = a
            A[3, :2] = g * Phi[iq]
            A[3, 2] = g * Gam[iq, 0]
            A[3, 3] = 1 - g
            B = np.zeros((4, 2))
            B[2, :] = 1 - a                      # xi (block) and c act alike
            C = np.zeros((2, 4))
            C[1, 3] = 1.0                        # y = s ; eta = c (through D)
            D = np.array([[0.0, 1.0], [0.0, 0.0]])
            cache[key] = (A, B, C, D, 1, 1)
        out.append(cache[key])
    return out


MATRIX = (
    ("true", "true model", 1.0, 0, 1.0, 0.1, False),
    ("true20", "true model", 1.0, 0, 1.0, 0.2, False),
    ("eff0.9", "effectiveness x 0.9", 0.9, 0, 1.0, 0.2, False),
    ("eff1.1", "effectiveness x 1.1", 1.1, 0, 1.0, 0.2, False),
    ("eff0.5", "effectiveness x 0.5", 0.5, 0, 1.0, 0.1, True),
    ("eff0.8", "effectiveness x 0.8", 0.8, 0, 1.0, 0.1, True),
    ("eff1.25", "effectiveness x 1.25", 1.25, 0, 1.0, 0.1, True),
    ("eff1.5", "effectiveness x 1.5", 1.5, 0, 1.0, 0.1, True),
    ("eff2", "effectiveness x 2", 2.0, 0, 1.0, 0.1, True),
    ("eff10", "effectiveness x 10", 10.0, 0, 1.0, 0.1, True),
    ("sign", "sign flip (x -1)", -1.0, 0, 1.0, 0.1, True),
    ("delay30", "input delay 30 ms", 1.0, 3, 1.0, 0.1, True),
    ("delay80", "input delay 80 ms", 1.0, 8, 1.0, 0.1, True),
    ("wsp0.7", "short-period frequency x 0.7", 1.0, 0, 0.7, 0.1, True),
    ("wsp1.4", "short-period frequency x 1.4", 1.0, 0, 1.4, 0.1, True),
)


def matrix_model(row, mach, altitude_m, dt=0.01, sensor_corner=100.0):
    """The model of one :data:`MATRIX` row at a flight condition.

    The true model is the plant's own linearisation with actuator and gyro
    filter (:func:`linearised_f16_model`) and a real ``elevator_eff`` block;
    the wrong ones change its control power, add an input delay or scale its
    short-period frequency.

    Returns
    -------
    LFTSystem
    """
    _, _, eff, delay, wsp, _, _ = row
    base = linearised_f16_model(mach, altitude_m, dt=dt, sensor_corner=sensor_corner,
                                short_period_scale=wsp)
    return with_input_change(base, eff, delay) if (eff != 1.0 or delay) else base
