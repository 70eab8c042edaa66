"""The keys of every ``lpv-design COMMAND --json`` object: one vocabulary, documented once.

Not a sub-command (no ``NAME``). :data:`SCHEMA` is the single source of the result
keys: ``python -m lpv_design.cli_docs`` writes it into docs/cli.md ("JSON results")
and ``tests/test_result_schema.py`` checks each command's output against it.

Vocabulary (:data:`RULES`):

* SI units, the unit in the key: ``_s``, ``_m``, ``_m_s``, ``_rad``, ``_rad_s``,
  ``_db`` (:data:`UNIT_SUFFIX`); no suffix means dimensionless, a count, a flag
  or text.
* Flight conditions (``hq[]`` points, ``misses[]``, ``mu_peak_at``, boxes) are keyed
  by :func:`lpv_design.synthesis.closed_loop_hq.condition_key`: the scheduling
  parameter's name plus its unit (``mach``, ``altitude_m``); ``<condition>`` below.
* Every file a command writes is under ``files`` (role -> path; figures are a
  list ``files.figures``); a file it reads is ``controller_file`` or in ``sources``.
* One shape per concept: a missed point is always ``{<condition>, level,
  failed: [criterion], error}`` (:data:`MISS_FIELDS`).

Line format of a schema entry: ``KEY TYPE UNIT DESCRIPTION``. ``KEY`` is dotted
(``files.controller``), ``[]`` marks list items (``hq[].t1_s``), a trailing ``?``
an optional key, ``<name>`` a free-form key (block or patch names) and
``<condition>`` the condition keys. ``UNIT`` is ``-`` for none.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["level_counts", "SCHEMA", "Field", "fields", "check_result", "schema_markdown",
           "UNIT_SUFFIX",
           "RULES", "mu_evaluation", "frozen_grid", "condition"]

#: unit -> required key suffix
UNIT_SUFFIX = {"s": "_s", "m": "_m", "m/s": "_m_s", "rad": "_rad", "rad/s": "_rad_s",
               "dB": "_db"}

RULES = [
    "SI units with the unit in the key: " + ", ".join(
        f"`{s}` ({u})" for u, s in UNIT_SUFFIX.items()) + "; no suffix: dimensionless, a "
    "count, a flag or text.",
    "Flight conditions are keyed by parameter name plus unit, from the problem's scheduling "
    "blocks (`mach`, `altitude_m`, `h_ft` for a block in ft): `<condition>` below.",
    "Every file a command writes is under `files` (role -> path; `files.figures` is a list); "
    "files it reads are `controller_file` or in `sources` (problem, model, weights with "
    "SHA-256 digests).",
    "A grid point that is not Level 1 has one shape everywhere (`misses[]`, bank "
    "`tries[].misses[]`): its condition, `level`, `failed` (the Level 1 criteria it misses: "
    "`criterion` (the hq key), `bound` (max/min), `value`, `limit`, `amount`, `normalised` = "
    "amount / limit) and `error` (why it was not rated, else null).",
    "Every μ value says what it is: `mu_evaluation` gives the frozen points, the frequencies "
    "and the weights it was computed with.",
]

#: the handling-quality point (analyze ``hq[]``; bank ``patches[].hq[]`` has the same keys)
_HQ = """
<condition>  float  -  flight condition (keys with units, see above)
patch?  str  -  bank: the patch that serves the point
stable  bool  -  frozen closed loop stable
q_ss?  float  -  steady-state pitch-rate gain r -> q (1 = no steady error); absent when unrated
steady_error?  float  -  1 - q_ss
t1_s  float|null  s  time of the maximum slope's tangent crossing (MIL-F-8785C t1)
dq2_dq1  float|null  -  second over first pitch-rate peak
delta_t_s  float|null  s  time between the first two pitch-rate peaks (Δt)
level  int|null  -  handling-quality level 1..3 (null: not rated)
vt_m_s?  float  m/s  true airspeed used for the Δt limits
level1_margin?  dict  -  per criterion how far inside the Level 1 limit (< 0: fails), in its units
level1_margin.t1_s?  float  s  0.12 s - t1
level1_margin.dq2_dq1?  float  -  0.30 - Δq2/Δq1
level1_margin.delta_t_max_s?  float  s  Δt upper limit - Δt
level1_margin.delta_t_min_s?  float  s  Δt - Δt lower limit
error?  str  -  why the point is not rated (e.g. unstable)
"""

#: a missed (not Level 1) point
MISS_FIELDS = """
<condition>  float  -  flight condition
patch?  str  -  bank: the patch that serves the point
level  int|null  -  its level (null: not rated)
failed  list  -  the Level 1 criteria it misses
failed[].criterion  str  -  the hq key (`t1_s`, `dq2_dq1`, `delta_t_s`)
failed[].bound  str  -  `max` or `min`
failed[].value  float  -  the point's value (units of the criterion)
failed[].limit  float  -  the Level 1 limit
failed[].amount  float  -  |value - limit|
failed[].normalised  float  -  amount / |limit|
error  str|null  -  why the point is not rated, else null
"""

_MU_EVAL = """
mu_evaluation  dict  -  what the μ numbers are: points, frequencies, weights
mu_evaluation.points  int  -  frozen scheduling points (max over them)
mu_evaluation.grid  str  -  how the points are placed
mu_evaluation.omega_points  int  -  frequencies
mu_evaluation.omega_min_rad_s  float  rad/s  lowest frequency
mu_evaluation.omega_max_rad_s  float  rad/s  highest frequency
mu_evaluation.weights  str|null  -  weights file (null: a weighted plant file)
"""

_SOURCES = """
sources  dict  -  what the result used: problem, model, weights (SHA-256), envelope, scheduling
sources.<name>  any  -  see docs/problems.md (`plant_file` and `plant_sha256` with --plant)
"""

_LFT = """
kind  str  -  model, plant or controller
states  list  -  state names
inputs  list  -  input signals
inputs[].name  str  -  signal name
inputs[].units  str  -  its units
outputs  list  -  output signals
outputs[].name  str  -  signal name
outputs[].units  str  -  its units
blocks  list  -  Δ blocks
blocks[].name  str  -  block name
blocks[].kind  str  -  scheduling, real_scalar, complex_scalar, complex_full
blocks[].size  int|list  -  repetitions (complex_full: [rows, cols])
blocks[].center?  float  -  scheduling: centre, block units
blocks[].half_range?  float  -  scheduling: half range, block units
blocks[].units?  str  -  scheduling: units
order  int  -  states plus Δ channels
sample_time_s  float|null  s  null: continuous time
"""

_DKD_ITER = """
iterations  list  -  one entry per D-K-D iteration
iterations[].index  int  -  1, 2, ...
iterations[].gamma  float  -  γ of the LPV synthesis
iterations[].gamma_opt  float  -  optimal γ of the LMIs
iterations[].mu_upper  float  -  μ upper bound peak
iterations[].mu_lower  float  -  μ lower bound peak
iterations[].mu_upper_centre  float  -  μ upper bound at the envelope centre
iterations[].mu_peak_omega_rad_s  float|null  rad/s  frequency of the μ peak
iterations[].mu_peak_at_infinity  bool  -  the peak is at ω = ∞
iterations[].worst_theta  dict  -  normalised scheduling point of the peak
iterations[].worst_theta.<name>  float  -  θ in [-1, 1]
iterations[].controller_order  int  -  states
iterations[].fit_orders  dict  -  D-scale fit order per block
iterations[].fit_orders.<name>?  int  -  order
iterations[].fit_errors_db  dict  -  D-scale fit error per block
iterations[].fit_errors_db.<name>?  float  dB  error
iterations[].times_s  dict  -  seconds per step
iterations[].times_s.<name>  float  s  synthesis, mu, fit, total
iterations[].retries  list  -  solver retries (text)
"""

_RATE = """
rate_bounds?  dict  -  rate bounds, block units per second
rate_bounds.<name>?  float  -  |dθ/dt| bound
design_grid?  int  -  rate-bounded design grid per parameter
basis_degree?  int  -  Lyapunov basis degree
rate_synthesis?  str  -  explicit or joint (--rate-synthesis)
"""

SCHEMA = {
    "model": _LFT + """
max_eval_error?  float  -  f16-paper: LFT vs polynomials, max abs
lower_bound_order?  int  -  rank lower bound on the order
naive_order?  int  -  order of the naive realisation
<name>?  any  -  f16-nonlinear/hl20: fit numbers (docs/f16_nonlinear.md, docs/hl20.md)
files  dict  -  files written
files.model  str  -  the lpv-lft/1 model file
""",
    "inspect": _LFT + """
name  str  -  the file's name
partition?  dict  -  generalised plant channel partition
partition.<name>?  any  -  channel lists
meta?  dict  -  the file's meta, verbatim
meta.<name>?  any  -  see docs/file_format.md
well_posed_cond_max  float|null  -  worst condition number of I - DΔ (null: order > 12)
""",
    "trim": """
alpha_rad  float  rad  angle of attack
throttle  float  -  throttle 0..1
elevator_rad  float  rad  elevator deflection
residual_norm  float  -  norm of the state derivative residual
mach  float  -  Mach number
altitude_m  float  m  altitude
vt_m_s  float  m/s  true airspeed
theta_rad  float  rad  pitch angle
pow  float  -  engine power, percent
xcg  float  -  centre of gravity, fraction of MAC
""",
    "simulate": """
aircraft  str  -  f16
xcg  float  -  centre of gravity, fraction of MAC
mach0  float  -  trim Mach number
altitude0_m  float  m  trim altitude
steps  int  -  integration steps
dt_s  float  s  integration step
duration_s  float  s  simulated time
step_time_s  float  s  time of the elevator step
elevator_trim_rad  float  rad  trim elevator
elevator_step_rad  float  rad  elevator step
q_peak_rad_s  float  rad/s  largest |q|, signed
t_q_peak_s  float  s  its time
q_final_rad_s  float  rad/s  final pitch rate
alpha_final_rad  float  rad  final angle of attack
delta_alpha_final_rad  float  rad  final alpha - trim alpha
mach_final  float  -  final Mach
altitude_final_m  float  m  final altitude
cpu_time_s  float  s  CPU time of the integration loop
real_time_factor  float  -  simulated s per CPU s
""",
    "synth": """
gamma  float  -  γ of the reconstructed controller
gamma_opt  float  -  optimal γ of the LMIs
order  int  -  controller states
blocks  dict  -  controller scheduling block sizes
blocks.<name>  int  -  repetitions
solve_time_s  float  s  LMI solve time
total_time_s  float  s  wall time
status  str  -  optimal, certified, verification_failed, pole_bound_exceeded
normalization?  str  -  envelope or spec
delta  float  -  back-off: γ = (1 + delta) γ_opt
fastest_controller_pole_rad_s  float  rad/s  largest frozen controller |pole|
cond_xcl?  float  -  condition number of the closed-loop Lyapunov matrix
verified?  dict|null  -  frozen-grid / analysis-LMI / simulation verification (null: --no-verify)
verified.grid_points?  int  -  frozen points
verified.all_stable?  bool  -  all frozen loops stable
verified.max_frozen_gain?  float  -  largest frozen closed-loop H∞ norm
verified.analysis_gamma?  float  -  γ of the independent analysis LMI
verified.analysis_certified?  bool  -  analysis LMI feasible
verified.max_controller_pole_rad_s?  float  rad/s  largest frozen controller |pole|
verified.sim_max_growth?  float  -  switching simulation: largest energy growth
verified.sim_v_monotone?  bool  -  Lyapunov function decreasing in the simulation
verified.theta_range?  float  -  |θ| range verified
verified.passed?  bool  -  all checks passed
""" + _RATE + """
fit?  dict  -  rate-bounded: polynomial fit of the controller
fit.degree?  int  -  degree used
fit.max_rel_error?  float  -  off-grid relative error
frozen_gamma_max?  float  -  rate-bounded: largest frozen closed-loop gain
certified?  dict|null  -  rate-bounded certificate of the shipped file (null: --no-verify)
certified.<name>?  any  -  gamma, grid sizes, sim_gain_max, ratio_to_gamma, time_s
sdp_size?  dict  -  rate-bounded: SDP size
sdp_size.<name>?  int  -  counts
files  dict  -  files written
files.controller  str  -  controller file
files.plant?  str  -  --save-plant: generalised plant file
""" + _SOURCES,
    "dkd": """
mu_history  list  -  μ upper bound peak per iteration
mu_lower_history  list  -  μ lower bound peak per iteration
gamma_history  list  -  γ per iteration
order  int  -  states of the written controller
times_s  list  s  wall time per iteration
best_iteration  int  -  iteration written (lowest μ)
stop_reason  str  -  why the iteration stopped
""" + _DKD_ITER + _MU_EVAL + _RATE + """
certified?  dict|null  -  rate-bounded certificate (null: --no-certify)
certified.<name>?  any  -  see docs/synthesis.md
trim_kept  bool  -  the controller file has a trim schedule
robust_performance  bool  -  μ peak < 1
total_time_s  float  s  wall time
files  dict  -  files written
files.controller  str  -  controller file
files.figures  list  -  mu_iterations.png (--figures)
""" + _SOURCES,
    "reduce": """
order  int  -  states after
order_before  int  -  states before
mu_peak_before  float  -  μ upper bound peak before
mu_peak_after  float  -  μ upper bound peak after
mu_lower_before  float  -  μ lower bound peak before
mu_lower_after  float  -  μ lower bound peak after
stable_after  bool  -  every frozen closed loop stable after
gamma_frozen_before  float  -  largest frozen closed-loop H∞ norm before
gamma_frozen_after  float  -  same after
error_bound  float  -  bound on ‖K - K_r‖∞: 2 Σ tail Hankel singular values (modal: the exact error)
hsv  list  -  Hankel singular values
n_unstable_kept  int  -  unstable/marginal states kept
method  str  -  residualize, truncate or modal
residualize_above_rad_s  float|null  rad/s  --residualize-above (null: not given)
n_fast_residualized  int  -  stable modes faster than that, residualised before --method
trim_kept  bool  -  trim schedule kept
d_scalings_refitted  bool  -  --refit-scalings: meta.d_scalings fitted to the reduced controller
robust_performance  bool  -  μ peak after < 1
total_time_s  float  s  wall time
""" + _MU_EVAL + """
files  dict  -  files written
files.controller  str  -  reduced controller file
""" + _SOURCES,
    "analyze": "\nhq  list  -  every grid point\n" + re.sub(r"(?m)^(?=\S)", "hq[].", _HQ) + """
controller_file  str  -  the controller or bank file analysed
controller_order  int  -  states (bank: the largest patch)
patches?  list  -  bank: patch names
envelope_fraction?  float|null  -  fraction of the half ranges used
envelope_box?  dict|null  -  sub-box of the scheduling ranges
envelope_box.<condition>?  list  -  [low, high]
certified_rate_bounded?  dict|null  -  rate-bounded certificate (null: no rate bounds)
certified_rate_bounded.<name>?  any  -  see docs/synthesis.md
mu_peak  float|null  -  μ upper bound peak over the same points (null: --no-mu)
mu_peak_at  dict|null  -  where
mu_peak_at.<condition>?  float  -  condition
mu_peak_at.patch?  str  -  bank: patch
mu_per_patch?  dict  -  bank: per patch
mu_per_patch.<name>?  dict  -  mu_peak, mu_peak_at, points, stable
stable_everywhere  bool  -  all frozen loops stable
level1_everywhere  bool  -  no misses
level_counts  dict  -  points per level
level_counts.<name>  int  -  "1", "2", "3", "none"
misses  list  -  the points that are not Level 1
""" + re.sub(r"(?m)^(?=\S)", "misses[].", MISS_FIELDS) + """
check_grid?  dict|null  -  off-grid check, N x N points over the same envelope (null: --check-grid 0)
check_grid.points_per_axis?  int  -  N
check_grid.stable_everywhere?  bool  -  all its frozen loops stable
check_grid.level_counts?  dict  -  points per level
check_grid.level_counts.<name>?  int  -  "1", "2", "3", "none"
check_grid.hq?  list  -  every check point (the hq[] shape)
check_grid.hq[].<name>?  any  -  the hq[] keys
check_grid.misses?  list  -  check points that are not Level 1 (the misses[] shape)
check_grid.misses[].<name>?  any  -  the misses[] keys
""" + _MU_EVAL.replace(
        "mu_evaluation  dict", "mu_evaluation?  dict") + """
total_time_s  float  s  wall time
files  dict  -  files written
files.figures  list  -  step_grid.png (--figures)
""" + _SOURCES,
    "screen": """
points  list  -  every point of the problem's analysis grid, in grid order
points[].<condition>  float  -  flight condition
points[].gamma  float  -  achieved H∞ norm of the best constant-D scaled pointwise loop
points[].d  float  -  that scaling of the uncertainty channels
points[].stable  bool  -  the pointwise loop r -> q is stable
points[].q_ss?  float  -  steady-state pitch-rate gain r -> q; absent when unrated
points[].steady_error?  float  -  1 - q_ss
points[].t1_s  float|null  s  t1 of the pointwise loop's step
points[].dq2_dq1  float|null  -  second over first pitch-rate peak
points[].delta_t_s  float|null  s  Δt
points[].level  int|null  -  handling-quality level 1..3 (null: not rated)
points[].error?  str  -  why the point is not rated
gamma_max  float  -  largest pointwise γ
gamma_max_at  dict  -  where
gamma_max_at.<condition>  float  -  condition
gamma_min  float  -  smallest pointwise γ
level_counts  dict  -  pointwise loops per level
level_counts.<name>  int  -  "1", "2", "3", "none"
level1_everywhere  bool  -  every pointwise loop Level 1
steady_error_max  float  -  largest |1 - q_ss| of the rated loops
total_time_s  float  s  wall time
""" + _SOURCES,
    "montecarlo": "\nseed  int  -  the sweep's seed (run i draws from default_rng([seed, i]))\n"
                  "runs  list  -  every run, in run order\nruns[].run  int  -  run index i\n"
                  + re.sub(r"(?m)^(?=\S)", "runs[].", _HQ) + """
runs[].input_gain  float  -  g of the input uncertainty δ(s) = g (a - s)/(a + s), in [-1, 1]
runs[].input_allpass_rad_s  float  rad/s  its all-pass corner a
runs[].uncertainty  dict  -  drawn value of each uncertainty block of the model
runs[].uncertainty.<name>?  float  -  normalised value within the block's bound
summary  dict  -  over all runs
summary.n_runs  int  -  runs
summary.level_counts  dict  -  runs per level
summary.level_counts.<name>  int  -  "1", "2", "3", "none"
summary.level1_all  bool  -  every run Level 1
summary.unstable_runs  int  -  runs with an unstable closed loop
summary.unrated_runs  int  -  stable runs that could not be rated (see runs[].error)
summary.t1_max_s  float|null  s  largest t1 of the rated runs
summary.dq2_dq1_max  float|null  -  largest Δq2/Δq1
summary.delta_t_min_s  float|null  s  smallest Δt
summary.delta_t_max_s  float|null  s  largest Δt
summary.steady_error_max  float|null  -  largest |1 - q_ss|
summary.worst_runs  dict  -  the run of each worst value (null: no rated run)
summary.worst_runs.<name>  int|null  -  t1_max_s, dq2_dq1_max, delta_t_min_s, delta_t_max_s, steady_error_max
misses  list  -  the runs that are not Level 1
misses[].run  int  -  run index
""" + re.sub(r"(?m)^(?=\S)", "misses[].", MISS_FIELDS) + """
sampling  dict  -  what the runs are drawn from
sampling.envelope_box  dict  -  flight conditions: uniform over this box
sampling.envelope_box.<condition>  list  -  [low, high]
sampling.input_allpass_range_rad_s  list  rad/s  a: log-uniform over [low, high]
sampling.uncertainty_bounds  dict  -  bound b of each model uncertainty block (uniform in [-b, b])
sampling.uncertainty_bounds.<name>?  float  -  b
envelope_fraction  float  -  fraction of the half ranges used
controller_file  str  -  the controller flown
controller_order  int  -  its states
total_time_s  float  s  wall time
""" + _SOURCES,
    "bank": """
patches  list  -  one entry per patch
patches[].name  str  -  patch name
patches[].box  dict  -  patch box
patches[].box.<condition>  list  -  [low, high]
patches[].mu_history  list  -  μ per D-K-D iteration
patches[].mu_full  float  -  μ of the D-K-D controller
patches[].mu_reduced  float  -  μ of the reduced controller
patches[].gamma  float  -  γ of the best iteration
patches[].order  int  -  reduced states
patches[].order_full  int  -  D-K-D states
patches[].stop_reason  str  -  D-K-D stop
patches[].error_bound?  float|null  -  reduction bound
patches[].times_s  dict  -  seconds
patches[].times_s.<name>  float  s  dkd, reduce, total
patches[].wp_gain  float  -  performance-weight multiplier g (g·Wp)
patches[].reduction_method  str  -  residualize or truncate
patches[].tries?  list  -  --hq-tune: every try of the Wp ladder
patches[].tries[].<name>?  any  -  gain, mu_full, mu_reduced, n_level1, n_points, miss, levels, misses (the misses[] shape), candidates, time_s; or gain and error
patches[].tune_reason?  str  -  why the kept try was kept
patches[].hq?  list  -  HQ at the patch's assigned points (the hq[] shape)
patches[].hq[].<name>?  any  -  <condition>, level, t1_s, dq2_dq1, delta_t_s, failed
mu_peak  float  -  largest reduced μ over the patches
""" + _MU_EVAL + """
hq_tune?  dict  -  --hq-tune settings
hq_tune.wp_gains?  list  -  multipliers tried
hq_tune.orders?  list  -  orders rated
hq_tune.hq_grid?  int  -  rating grid size
hq_tune.wp_gain_per_patch?  dict  -  kept multiplier per patch
hq_tune.wp_gain_per_patch.<name>?  float  -  g
robust_performance  bool  -  μ peak < 1
total_time_s  float  s  wall time
files  dict  -  files written
files.bank  str  -  the lpv-bank/1 file
files.controllers  list  -  reduced patch controllers
""" + _SOURCES,
    "validate": """
invalidated  bool  -  γ > 1 + tolerance at some line
gamma_max  float  -  largest γ
frequencies_rad_s  list  rad/s  excited lines used
gamma  list  -  γ per line
gamma_upper  list  -  complex-relaxation γ per line
method  str  -  test used
structure  str  -  full or structured
solve_time_s  float  s  time of the test
tolerance  float  -  tol
inconclusive_frequencies_rad_s  list  rad/s  lines where the test is inconclusive
notes  list  -  what was assumed or noticed (text)
delta_bound  dict  -  uncertainty bound per block
delta_bound.<name>  any  -  number or {num, den}
delta_source  str  -  where the bound came from
noise_source  str  -  spec or data
noise_origin  str  -  where the noise level came from
noise_std_per_sample  float|null  -  stated sensor noise std (null: estimated)
noise_bound  list  -  noise bound per line
noise_description  str  -  how the noise bound was formed
excitation  dict  -  excitation used
excitation.source  str  -  bag, option or detected
excitation.period_s  float  s  multisine period
excitation.lines  int  -  excited lines
excitation.<name>?  any  -  more excitation details
flight_condition  dict  -  stated operating point checks
flight_condition.<condition>?  dict  -  mean, min, max (and point, tolerance)
schedule  dict  -  mean scheduling values of the run
schedule.<condition>?  float  -  mean (empty for a frozen model)
schedule_spread  dict  -  largest deviation from the mean
schedule_spread.<condition>?  float  -  spread
period_s  float  s  period used
n_frequencies  int  -  lines used
worst_frequency_rad_s  float  rad/s  line of gamma_max
gamma_complex_relaxation?  list  -  structured test: γ of the complex relaxation per line
gamma_complex_relaxation_max?  float  -  its largest value
files  dict  -  files written
files.figures  list  -  γ(ω) figure (--plot)
""",
    "weights": """
order  int  -  order of W_Delta(s)
gain  float  -  high-frequency gain
zeros_rad_s  list  rad/s  corner frequencies of the zeros (s = -z)
poles_rad_s  list  rad/s  corner frequencies of the poles (s = -p)
fit  dict  -  over-bound fit statistics
fit.<name>  float  dB  max_over_db, mean_over_db, min_over_db
n_runs  int  -  runs used
frequencies_rad_s  list  rad/s  lines
w_delta_min  list  -  smallest |W_Delta| per line
noise_sigma_per_sample  float  -  largest estimated noise std
schedules  list  -  mean schedule per run
schedules[].<condition>  float  -  mean
notes  list  -  notes per run (text)
files  dict  -  files written
files.weights  str  -  lpv-weights/1 file
files.figures  list  -  weight figure (--plot)
""",
    "demo": """
problem  str  -  f16 or hl20
total_time_s  float  s  wall time
stages  list  -  timed stages
stages[].stage  str  -  stage name
stages[].time_s  float  s  its wall time
model_order?  int  -  hl20: model order
mu_history?  list  -  f16: D-K-D μ per iteration
controller_order?  int  -  f16: reduced states
mu_reduced?  float  -  f16: μ of the reduced controller
hq_levels?  list  -  f16: level per grid point
flight_level?  int  -  f16: level of the ROS 2 flight
validation?  dict  -  f16: offline validation
validation.invalidated?  bool  -  verdict
validation.gamma_max?  float  -  largest γ
envelope_flight?  dict  -  f16 without --quick: the envelope-crossing climb
envelope_flight.level1_steps?  int  -  rated pitch-rate steps at Level 1
envelope_flight.rated_steps?  int  -  rated steps
bank?  dict  -  f16 with a bank
bank.mu_peak?  float  -  largest patch μ
bank.level_counts?  dict  -  points per level
bank.level_counts.<name>?  int  -  count
bank.flight_levels?  list  -  level per bank flight
files  dict  -  files written
files.report  str  -  report.html
files.summary  str  -  summary.json (every stage's result)
""",
}


def frozen_grid(n_grid, over="the normalised design envelope [-1, 1]"):
    """``mu_evaluation.grid`` of a regular frozen grid: "3 frozen points per parameter over ..."."""
    return f"{n_grid} frozen points per parameter over {over}"


def mu_evaluation(points, grid, omegas, weights):
    """The ``mu_evaluation`` object: what a μ number is the maximum over.

    Parameters
    ----------
    points : int
        Frozen scheduling points.
    grid : str
        How they are placed (e.g. "3 x 3 over the normalised design envelope").
    omegas : array_like
        Frequencies, rad/s.
    weights : str or None
        Weights file (None: the weighted plant came from a file).
    """
    import numpy as np

    w = np.asarray(omegas, float)
    return {"points": int(points), "grid": grid, "omega_points": int(w.size),
            "omega_min_rad_s": float(w.min()), "omega_max_rad_s": float(w.max()),
            "weights": None if weights is None else str(weights)}


def level_counts(hq):
    """Points per handling-quality level of ``hq[]`` entries (``"none"``: not rated)."""
    counts = {str(lv): sum(1 for d in hq if d.get("level") == lv) for lv in (1, 2, 3)}
    counts["none"] = sum(1 for d in hq if d.get("level") is None)
    return counts


def condition(point, blocks):
    """``{condition key: value}`` of ``{block name: value}`` (``blocks``: name -> units or Block)."""
    from lpv_design.synthesis.closed_loop_hq import condition_key

    def units(n):
        b = blocks[n]
        return b if isinstance(b, str) else b.units

    return {condition_key(n, units(n)): float(v) for n, v in point.items()}


@dataclass(frozen=True)
class Field:
    """One documented result key."""

    key: str
    type: str
    unit: str
    description: str

    @property
    def path(self):
        """Key without the optional marker."""
        return self.key.rstrip("?")

    @property
    def optional(self):
        return self.key.endswith("?")


def fields(command):
    """The :class:`Field` list of ``command``."""
    out = []
    for line in filter(str.strip, SCHEMA[command].splitlines()):
        key, typ, unit, desc = re.split(r"\s{2,}", line.strip(), maxsplit=3)
        out.append(Field(key, typ, "" if unit == "-" else unit, desc))
    return out


def _children(flds, parent):
    """Documented direct children of ``parent`` ("" = top level): {name: Field}."""
    pre = parent + "." if parent else ""
    out = {}
    for f in flds:
        p = f.path
        if p.startswith(pre) and "." not in p[len(pre):]:
            out[p[len(pre):]] = f
    return out


def _walk(flds, parent, value, conditions, where, problems):
    if isinstance(value, list):
        if parent and _children(flds, parent + "[]"):
            for item in value:
                _walk(flds, parent + "[]", item, conditions, f"{where}[]", problems)
        return
    kids = _children(flds, parent)
    if not kids or not isinstance(value, dict):
        return
    free = "<name>" in kids
    named = {k: f for k, f in kids.items() if not k.startswith("<")}
    allowed = set(named) | (set(conditions) if "<condition>" in kids else set())
    for key, item in value.items():
        if key in allowed:
            sub = f"{parent}.{key}" if parent else key
            _walk(flds, sub if key in named else parent + ".<condition>", item, conditions,
                  f"{where}.{key}" if where else key, problems)
        elif not free:
            problems.append(f"{where or 'result'}: undocumented key {key!r}")
    for key, f in named.items():
        if not f.optional and key not in value:
            problems.append(f"{where or 'result'}: documented key {key!r} missing")
    if "<condition>" in kids and not kids["<condition>"].optional:
        for c in conditions:
            if c not in value:
                problems.append(f"{where or 'result'}: condition key {c!r} missing")


def check_result(command, result, conditions=()):
    """Problems (list of str, empty = conforms) of ``result`` against :data:`SCHEMA`.

    Parameters
    ----------
    command : str
    result : dict
        The command's ``--json`` object.
    conditions : sequence of str
        The condition keys (:func:`~lpv_design.synthesis.closed_loop_hq.condition_key`)
        the ``<condition>`` entries stand for.
    """
    problems = []
    flds = fields(command)
    for f in flds:
        last = f.path.rsplit(".", 1)[-1]
        suffix = UNIT_SUFFIX.get(f.unit)
        if f.unit and suffix is None:
            problems.append(f"schema {f.key}: unit {f.unit!r} has no key suffix")
        elif suffix and not last.startswith("<") and not last.endswith(suffix):
            problems.append(f"schema {f.key}: unit {f.unit} needs the suffix {suffix}")
    _walk(flds, "", result, list(conditions), "", problems)
    return list(dict.fromkeys(problems))


def schema_markdown():
    """docs/cli.md section "JSON results": the rules and one table per command."""
    out = ["## JSON results", "",
           "Generated from `lpv_design/commands/result_schema.py`. The tests run every "
           "command and check its `--json` object against these tables (which test runs "
           "which: `tests/test_result_schema.py`).", ""]
    out += [f"* {r}" for r in RULES] + [""]
    out += ["Key notation: `a.b` is key `b` inside `a`, `a[].b` key `b` of each item of list "
            "`a`, `?` marks a key that may be absent, `<name>` any key (block, patch or "
            "step names), `<condition>` the condition keys.", ""]
    for command in sorted(SCHEMA):
        out += [f"### `lpv-design {command} --json`", "", "| key | type | unit | meaning |",
                "|---|---|---|---|"]
        for f in fields(command):
            desc = f.description.replace("|", "\\|")
            out.append(f"| `{f.key}` | {f.type.replace('|', ' or ')} | {f.unit or ''} | "
                       f"{desc} |")
        out.append("")
    return "\n".join(out)
