"""Run the end-to-end demo: model -> D-K-D -> reduce -> verify -> fly over ROS 2 -> validate -> report.

Stages (each timed; products under ``--out-dir``, default build/demo/):

1. LPV model fitted to trimmed linearisations of the nonlinear F-16
   (``f16_nonlinear_model.yaml``);
2. one controller for the whole envelope: rate-bounded D-K-D of the ``f16-envelope``
   problem on that model (``controller_dkd.yaml``, ``mu_iterations.png``); with
   ``--quick`` the smaller half-envelope design for arbitrarily fast parameters;
3. controller reduction to ``--order`` states (``controller.yaml``);
4. verification on frozen linear closed loops: handling-quality grid, the 9 x 9 check grid
   and μ (``step_grid.png``); ``--certify`` adds the rate-bounded certificate;
5. flights over real ROS 2 nodes (plant, pilot, scheduler, validator; a
   subprocess, because ``lpv_design`` never imports rclpy): a pitch-rate
   step (``closed_loop.json/png``) and a multisine run recorded to the
   rosbag2 directory ``flight_bag/`` with the live validator running;
6. offline validation of the recording against the design model
   (``validation.json``, the ``lpv-design validate --json`` object);
7. (not with ``--quick``) the envelope-crossing climb over ROS 2 (autopilot, scheduler,
   plant; ``envelope_flight/``), every pitch-rate doublet rated;
8. the comparison: a full-envelope controller bank (``bank/``, ``--bank none`` skips it);
9. ``report.html`` with every figure and number, and ``summary.json``.

``--problem hl20`` instead builds the HL-20 LFT-LPV model and its figures
and writes the report of that modelling pipeline.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from lpv_design.errors import LPVError

NAME = "demo"

#: the headline design: one controller for the full envelope with rate bounds (docs/dkd.md,
#: "Rate-bounded D-K-D"), on the nonlinear-fit model; first-order D-scale fits keep the
#: scaled plant small enough for minutes per iteration
HEADLINE = ["--problem", "f16-envelope", "--fit-order", "1", "--no-certify"]
#: its reduction: the modes beyond 50 rad/s (2.5 x the actuator's 20.2 rad/s) residualised,
#: then balanced residualisation (docs/dkd.md, "Controller reduction"); the design on the
#: nonlinear-fit model has 6 modes below 50 rad/s, so its default order is 6; the reduced
#: file records D-scalings fitted to itself, for the certificate
HEADLINE_REDUCTION = ["--method", "residualize", "--residualize-above", "50", "--refit-scalings"]
HEADLINE_ORDER = 6
#: grid of the headline's rate-bounded certificate in `analyze` (the SDP has 2(n-1)+1 points
#: per parameter) and its refinement rounds (docs/synthesis.md, "Certificate of the shipped
#: file")
HEADLINE_CERTIFY = ["--certify-grid", "5", "--certify-refine", "2"]
#: --quick: the smaller half-envelope design (arbitrarily fast parameters, docs/dkd.md)
F16_WEIGHTS = "params/f16_weights_dkd.yaml"


def configure(parser):
    parser.add_argument("--out-dir", default="build/demo", help="where the products go")
    parser.add_argument("--problem", choices=("f16", "hl20"), default="f16")
    parser.add_argument("--quick", action="store_true",
                        help="reduced version for the test suite (< 3 min): the half-envelope "
                             "design for arbitrarily fast parameters instead of the full-envelope "
                             "rate-bounded one, coarser grids, no envelope-crossing flight")
    parser.add_argument("--iterations", type=int, default=2, help="D-K-D iterations (default 2)")
    parser.add_argument("--certify", action="store_true",
                        help="also run the rate-bounded certificate of the reduced controller "
                             "in the verification stage (tens of minutes on 2 cores; not with "
                             "--quick, whose design has no rate bounds)")
    parser.add_argument("--order", type=int, default=None,
                        help=f"reduced controller order (default {HEADLINE_ORDER}, --quick 7)")
    parser.add_argument("--envelope-fraction", type=float, default=None,
                        help="--quick: design envelope as a fraction of the scheduling half "
                             "ranges (default 0.5)")
    parser.add_argument("--weights", default=None,
                        help=f"weights file (default: the f16-envelope problem's; --quick "
                             f"{F16_WEIGHTS})")
    parser.add_argument("--bank", default="2x1", metavar="NxM",
                        help="also design a full-envelope controller bank of NxM (Mach x "
                             "altitude) patches, verify it on the full grid and fly it over "
                             "ROS 2 (default 2x1; 'none' skips it). --quick tunes with the one "
                             "Wp gain 2 and 2 D-K-D iterations instead of the 1, 1.5, 2, 3 ladder")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _cli(argv):
    """Run one ``lpv-design`` sub-command in-process and return its result dict."""
    from lpv_design.commands.parser import build_parser

    args = build_parser().parse_args([str(a) for a in argv])
    return args._run(args)


class _Stages:
    def __init__(self):
        self.rows = []

    def run(self, name, func):
        print(f"[demo] {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        result = func()
        dt = time.perf_counter() - t0
        self.rows.append({"stage": name, "time_s": round(dt, 2)})
        print(f"[demo] {name}: {dt:.1f} s", file=sys.stderr, flush=True)
        return result


def _package_file(rel):
    """A shipped file (params/...) relative to the repository/installation."""
    here = Path(__file__).resolve().parents[2] / rel
    if here.exists():
        return here
    if Path(rel).exists():
        return Path(rel)
    raise LPVError(f"cannot find {rel} (run from the repository or pass it explicitly)")


def _fly(controller, out, validation_model, mach=0.6, altitude_m=4572.0):
    cmd = [sys.executable, "-m", "sim_nodes.demo_flight", "--controller", str(controller),
           "--out-dir", str(out), "--plant", "f16", "--mach", str(mach),
           "--altitude-m", str(altitude_m)]
    if validation_model is not None:
        cmd += ["--validation-model", str(validation_model)]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=900, env=env)
    if proc.returncode != 0:
        raise LPVError("ROS flight failed: " + (proc.stderr.strip().splitlines() or ["?"])[-1])
    return json.loads(proc.stdout)


def write_validation_model(model_file, weights_file, path, mach=0.6, altitude_m=4572.0):
    """The design model as a validation hypothesis, written to ``path``.

    Design model frozen at the flight condition + actuator + gyro filter
    (the simulation's sampling), with the design's own uncertainty: a
    complex input-multiplicative block bounded by the D-K-D weight
    ``W_u(s)`` of ``weights_file``; operating point = the flight condition,
    within 0.02 Mach / 200 m (the drift of a 40 s multisine flight under the
    pitch-rate controller). ``lpv-design validate`` needs no other flag.
    """
    import numpy as np

    from lpv_design.io import read_lft, write_lft
    from lpv_design.synthesis.pitch_rate_plant import load_weights
    from lpv_design.problems.validation_cases import linearised_f16_model

    frozen = read_lft(model_file).lft.evaluate({"mach": mach, "altitude": altitude_m})
    m = linearised_f16_model(airframe=(np.asarray(frozen.A), np.asarray(frozen.B)),
                             sensor_corner=100.0, block=("input_unc", "complex_scalar"))
    num, den = load_weights(weights_file).uncertainty_weight
    return write_lft(path, m, kind="plant", name=f"f16_design_model_at_M{mach:g}_h{altitude_m:g}m",
                     bounds={"input_unc": {"num": [float(x) for x in num],
                                           "den": [float(x) for x in den]}},
                     validation={"operating_point": {"mach": mach, "altitude": altitude_m},
                                 "operating_tolerance": {"mach": 0.02, "altitude": 200.0}},
                     meta={"source": str(model_file), "weights": str(weights_file),
                           "frozen_at": {"mach": mach, "altitude_m": altitude_m},
                           "uncertainty": "input_unc: complex input multiplicative, bounded "
                                          "by the design weight W_u(s)"})


def _run_f16(args, out, stages):
    quick = bool(args.quick)
    if quick and args.certify:
        raise LPVError("--certify: the --quick design has no rate bounds to certify")
    if not quick and args.envelope_fraction is not None:
        raise LPVError(f"--envelope-fraction={args.envelope_fraction}: applies to --quick (the "
                       f"half-envelope design); the demo's design covers the full envelope")
    model_file = out / "f16_nonlinear_model.yaml"
    k_full = out / "controller_dkd.yaml"
    k_red = out / "controller.yaml"
    grid = ["--grid", "3", "--omega-points", "41" if quick else "73"]
    s = {}
    s["model"] = stages.run("LPV model from the nonlinear F-16", lambda: _cli(
        ["model", "f16-nonlinear", "--out", model_file]))
    if quick:
        weights = Path(args.weights) if args.weights else _package_file(F16_WEIGHTS)
        frac = 0.5 if args.envelope_fraction is None else args.envelope_fraction
        design = ["--problem", "f16-paper", "--weights", weights, "--envelope-fraction", frac]
        reduction, certify, order = [], ["--no-certify"], args.order or 7
        s.update(design="half envelope, arbitrarily fast parameters", envelope_fraction=frac)
    else:
        from lpv_design.problems.problem_file import find_problem

        weights = Path(args.weights or find_problem("f16-envelope").weights_file)
        design = [*HEADLINE, "--weights", weights]
        reduction = HEADLINE_REDUCTION
        certify = HEADLINE_CERTIFY if args.certify else ["--no-certify"]
        order = args.order or HEADLINE_ORDER
        s.update(design="full envelope, rate-bounded (f16-envelope problem)",
                 envelope_fraction=1.0)
    s["weights"] = str(weights)
    s["dkd"] = stages.run("D-K-D design", lambda: _cli(
        ["dkd", *design, "--model", model_file, "--iterations", args.iterations,
         "--out", k_full, "--figures", out, *grid]))
    s["reduce"] = stages.run("controller reduction", lambda: _cli(
        ["reduce", "--controller", k_full, "--order", order, *reduction, "--out", k_red,
         *grid]))
    # model, weights, envelope and rate bounds come from the controller files' design record
    s["analyze"] = stages.run("verification: frozen-grid HQ, mu and the rate-bounded "
                              "certificate" if args.certify else "verification: frozen-grid HQ "
                              "and mu", lambda: _cli(
                                  ["analyze", "--controller", k_red, "--figures", out,
                                   *certify]))
    vmodel = write_validation_model(model_file, weights, out / "validation_model.yaml")
    s["flight"] = stages.run("flights over ROS 2 (plant, pilot, scheduler, validator)",
                             lambda: _fly(k_red, out, vmodel))
    s["validation"] = stages.run("offline validation of the recorded bag", lambda: _cli(
        ["validate", "--model", vmodel, "--bag", out / "flight_bag",
         "--plot", out / "validation_gamma.png"]))
    (out / "validation.json").write_text(json.dumps(_plain(s["validation"]), indent=2))
    if not quick:
        s["envelope_flight"] = stages.run(
            "envelope-crossing climb over ROS 2 (autopilot, scheduler, plant)",
            lambda: _fly_envelope(k_red, out / "envelope_flight"))
    if args.bank != "none":
        s["bank"] = _run_bank(args.bank, model_file, _package_file(F16_WEIGHTS), out / "bank",
                              stages, quick=True)
    s["stages"] = stages.rows
    stages.run("report", lambda: _report_f16(out, s))
    return s


def _fly_envelope(controller, out):
    """The envelope-crossing climb (``sim_nodes.envelope_flight``, a subprocess: no rclpy in
    lpv_design); its JSON result."""
    cmd = [sys.executable, "-m", "sim_nodes.envelope_flight", "--controller", str(controller),
           "--out", str(out)]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800, env=env)
    if proc.returncode != 0:
        raise LPVError("envelope flight failed: " + (proc.stderr.strip().splitlines()
                                                     or ["?"])[-1])
    return json.loads(proc.stdout)


#: bank flights (Mach, altitude m): the design centre and one point in each of two other patches
BANK_FLIGHTS = ((0.6, 4572.0), (0.5, 3000.0), (0.7, 6000.0))


def _run_bank(patches, model_file, weights, out, stages, quick):
    """Controller bank over the full envelope: design, full-grid verification, ROS flights."""
    b = {"patches": patches}
    tuning = ["--iterations", "2", "--wp-gains", "2"] if quick else ["--iterations", "3"]
    b["design"] = stages.run(f"controller bank {patches} (full envelope, HQ-tuned)", lambda: _cli(
        ["bank", "--model", model_file, "--weights", weights, "--patches", patches,
         "--overlap", "0.1", "--order", "7", "--hq-tune", *tuning, "--out", out]))
    bank_file = out / "bank.yaml"
    b["analyze"] = stages.run("bank verification: full-grid HQ and mu", lambda: _cli(
        ["analyze", "--controller", bank_file, "--figures", out]))
    b["flights"] = stages.run("bank flights over ROS 2", lambda: [
        _fly(bank_file, out / f"flight_M{m:g}_h{h:.0f}m", None, mach=m, altitude_m=h)
        for m, h in BANK_FLIGHTS])
    from lpv_design.bank import read_bank

    loaded = read_bank(bank_file)
    for f in b["flights"]:
        f["patch"] = loaded.patches[loaded.select({"mach": f["mach"],
                                                   "altitude": f["altitude_m"]})].name
    return b


def _run_hl20(args, out, stages):
    s = {}
    model_file = out / "hl20_model.yaml"
    s["model"] = stages.run("HL-20 LFT-LPV model", lambda: _cli(
        ["model", "hl20", "--fit-order", "3", "--out", model_file]))
    from lpv_design.problems import hl20_figures

    figs = stages.run("HL-20 figures", lambda: hl20_figures.write_figures(out))
    s["figures"] = {name: str(p) for name, p in figs.items()}
    stages.run("report", lambda: _report_hl20(out, s))
    return s


def _plain(obj):
    from lpv_design.io import plain_data

    return plain_data(obj)


def _fig(out, name, caption):
    p = out / name
    return [(caption, p)] if p.exists() else []


def _hq_table(a, bank=False):
    """The frozen-grid table of an analyze result: each point's level, steady-state error and,
    when it is not Level 1, why (and with a bank the patch serving it)."""
    from lpv_design.report import Table, level_class, miss_reason, misses_by_condition

    keys, by_point = misses_by_condition(a)
    rows = []
    for h in a["hq"]:
        rows.append([h["mach"], h["altitude_m"], *([h.get("patch")] if bank else []),
                     h["t1_s"], h["dq2_dq1"], h["delta_t_s"],
                     "—" if h.get("q_ss") is None else h["q_ss"],
                     "—" if h.get("steady_error") is None else round(100 * h["steady_error"], 3),
                     h["level"], miss_reason(by_point.get(tuple(h[k] for k in keys)))])
    return Table(["Mach", "altitude m", *(["patch"] if bank else []), "t1 s", "Δq2/Δq1",
                  "Δt s", "q_ss (r → q DC gain)", "steady error %", "Level",
                  "why not Level 1 (value vs Level 1 limit)"],
                 rows, [level_class(h["level"]) for h in a["hq"]])


def _steady_text(a):
    """One sentence on the steady-state error over an analyze result's grid."""
    errs = [h["steady_error"] for h in a["hq"] if h.get("steady_error") is not None]
    if not errs:
        return "No point was rated, so there is no steady-state error to report."
    return (f"Steady-state error of the pitch-rate step (1 − q_ss, q_ss = closed-loop DC gain "
            f"r → q): {100 * min(errs):.2f} to {100 * max(errs):.2f} % over the rated points "
            f"(the Level 1 criteria t1, Δq2/Δq1 and Δt do not include it).")


def _report_f16(out, s):
    from lpv_design.report import (Section, Table, key_value_table, miss_reason, mu_basis,
                                   write_report)

    m, d, r, a, f, v = (s[k] for k in ("model", "dkd", "reduce", "analyze", "flight",
                                        "validation"))
    mu_note = (
        f"Which μ is which. All are robust-performance μ upper bounds of the weighted closed "
        f"loop, each the maximum over its own set of frozen points. D-K-D "
        f"({d['mu_history'][d['best_iteration'] - 1]:.4g}) and reduction "
        f"({r['mu_peak_before']:.4g} → {r['mu_peak_after']:.4g}): "
        f"{mu_basis(r.get('mu_evaluation'))}. Verification "
        f"({'—' if a.get('mu_peak') is None else format(a['mu_peak'], '.4g')}): "
        f"{mu_basis(a.get('mu_evaluation'))}. A different point set gives a different "
        f"maximum; robust performance needs all of them below 1.")
    sections = [
        Section("Design model", [
            "Short-period LPV model fitted to trimmed linearisations of the nonlinear F-16 "
            "(Stevens & Lewis data) on the paper's grid, as an LFT in normalised Mach and "
            "altitude. Fit residuals per coefficient below."],
            [Table(["block", "kind", "size"], [[b["name"], b["kind"], b["size"]]
                                                for b in m["blocks"]]),
             Table(["coefficient", "fit RMS"], [[k, v_] for k, v_ in
                                                 m.get("fit_rms", {}).items()])]),
        Section("D-K-D iterations", [
            f"Design: {s['design']}; weights {s['weights']}; envelope "
            f"{s['envelope_fraction']} of the scheduling half ranges around M 0.6 / 15000 ft"
            f"{_rate_text(d)}. Stop: {d.get('stop_reason')}. "
            f"μ per iteration: {mu_basis(d.get('mu_evaluation'))}."],
            [Table(["iteration", "gamma", "mu upper", "mu lower", "order"],
                   [[i + 1, g, mu, ml, it.get("controller_order")] for i, (g, mu, ml, it) in
                    enumerate(zip(d["gamma_history"], d["mu_history"], d["mu_lower_history"],
                                  d.get("iterations", [{}] * len(d["mu_history"]))))])],
            _fig(out, "mu_iterations.png", "mu upper bound versus frequency per iteration")),
        Section("Controller reduction", [
            f"Order {d['order']} -> {r['order']}; μ peak {r['mu_peak_before']:.4g} -> "
            f"{r['mu_peak_after']:.4g} ({mu_basis(r.get('mu_evaluation'))}).", mu_note]),
        Section("Frozen-grid handling qualities (reduced controller, linear models)",
                [t for t in (
                    f"μ peak {'—' if a.get('mu_peak') is None else format(a['mu_peak'], '.4g')} "
                    f"({mu_basis(a.get('mu_evaluation'))}); stable everywhere: "
                    f"{a.get('stable_everywhere')}; Level counts "
                    f"{_counts_text(a.get('level_counts'))}.", _steady_text(a),
                    _certificate_text(a.get("certified_rate_bounded"))) if t],
                [_hq_table(a)],
                _fig(out, "step_grid.png", "pitch rate per unit command step q/r [-] versus "
                     "time after the step [s], one panel per grid point, with the Level 1 limits")),
        Section("Nonlinear closed loop over ROS 2 DDS", [
            f"Pitch-rate step at M {f['mach']} / {f['altitude_m']:.0f} m on the nonlinear F-16, "
            f"q recorded from /flight/pitch_rate: t1 {f['t1_s']:.3f} s, Δq2/Δq1 "
            f"{f['dq2_dq1']:.3f}, Δt {f['delta_t_s']:.3f} s -> Level {f['level']}; "
            f"steady-state error {100 * f['steady_error']:.2f} %. "
            + miss_reason({"failed": f["failed"], "level": f["level"]} if f["failed"] else None)],
            figures=_fig(out, "closed_loop.png",
                         "q, q_cmd, elevator, Mach, altitude (scheduling) with Level 1 limits")),
        Section("Model validation of the recorded flight", [
            f"Multisine flight recorded to {f['validation_flight']['files']['bag']}; the live "
            f"validator node's last verdict is in the first table. Offline: invalidated = "
            f"{v['invalidated']}, gamma_max = {v['gamma_max']:.4g} ({v.get('method')})."],
            [key_value_table(f["validation_flight"].get("validator"),
                             caption="live validator (last /diagnostics verdict)")],
            figures=_fig(out, "validation_gamma.png", "validation γ (smallest scaling of the "
                         "uncertainty and noise bounds that explains the data) versus "
                         "frequency [rad/s], with the unit line")),
        *_envelope_flight_sections(s.get("envelope_flight")),
        *_bank_sections(out, s.get("bank")),
        Section("Timing", tables=[Table(["stage", "seconds"],
                                        [[x["stage"], x["time_s"]] for x in s["stages"]])]),
    ]
    write_report(out / "report.html", "F-16 gain-scheduled pitch-rate design: end-to-end demo",
                 sections, footer="Generated by lpv-design demo")


def _certificate_text(c):
    """The rate-bounded certificate of ``analyze`` in one sentence ("" without one)."""
    if not c:
        return ""
    verdict = ("certified: robust performance along every trajectory within the rates"
               if c["gamma"] < 1.0 else "not certified (γ >= 1)")
    return (f"Rate-bounded certificate on the {'D-scaled ' if c['scaled_plant'] else ''}plant: "
            f"γ {c['gamma']:.4g} ({verdict}); SDP on {c['dense_grid_points']} points "
            f"{c['gamma_dense_grid']:.4g}, {c['between_points']} held-out points "
            f"{c['gamma_between']:.4g}, {len(c['rounds'])} SDP(s); simulated time-varying gain "
            f"{c['sim_gain_max']:.3g}.")


def _rate_text(d):
    """", rate bounds |dmach/dt| <= 0.1 1/s, ..." of a dkd result's ``rate_bounds``."""
    rb = d.get("rate_bounds")
    if not rb:
        return ", parameters arbitrarily fast"
    return ", rate bounds " + ", ".join(f"|d{k}/dt| <= {v['per_s']:g} {v['units']}"
                                        for k, v in rb.items())


def _envelope_flight_sections(e):
    """Report section of the envelope-crossing climb (none when the demo skipped it)."""
    if not e:
        return []
    from lpv_design.report import Section, Table, level_class

    rows = [[st["t_s"], st["mach"], st["altitude_m"], st["t1_s"], st["dq2_dq1"],
             st["delta_t_s"], round(100 * st["steady_error"], 3), st["level"]]
            for st in e["steps"]]
    rates = e["rates"]
    return [Section("Envelope-crossing climb on the nonlinear F-16 over ROS 2 DDS", [
        f"Autopilot node climbing and accelerating from M {e['start']['mach']:.3g} / "
        f"{e['start']['altitude_m']:.0f} m to M {e['end']['mach']:.3g} / "
        f"{e['end']['altitude_m']:.0f} m in {e['duration_s']:g} s with pitch-rate doublets, "
        f"the one scheduled controller flying throughout. Level 1 at {e['level1_steps']} of "
        f"{e['rated_steps']} rated steps; max |steady error| "
        f"{100 * e['max_abs_steady_error']:.2f} %. Measured rates: max |dM/dt| "
        f"{rates['mach']['max_abs_rate']:.3g} /s (bound {rates['mach']['bound']:g}), max "
        f"|dh/dt| {rates['altitude']['max_abs_rate']:.3g} m/s (bound "
        f"{rates['altitude']['bound']:g})."],
        [Table(["t s", "Mach", "altitude m", "t1 s", "Δq2/Δq1", "Δt s", "steady error %",
                "Level"], rows, [level_class(r[-1]) for r in rows])],
        [(f"q, q_cmd, elevator, Mach, altitude and Level per step", Path(p))
         for p in e["files"].get("figures", [])])]


def _bank_sections(out, b):
    """Report sections of the full-envelope bank (none when the demo skipped it)."""
    if not b:
        return []
    from lpv_design.report import Section, Table, level_class, mu_basis

    d, a = b["design"], b["analyze"]
    rows = [[p["name"], _box_text(p["box"]), " → ".join(f"{x:.3g}" for x in p["mu_history"]),
             p["mu_reduced"], p.get("wp_gain", 1.0), p["order"]] for p in d["patches"]]
    flights = [[f["mach"], f["altitude_m"], f["t1_s"], f["dq2_dq1"], f["delta_t_s"], f["level"],
                f["patch"]] for f in b["flights"]]
    counts = a.get("level_counts", {})
    return [
        Section(f"Full envelope: controller bank ({b['patches']} patches)", [
            "One LPV controller certified for arbitrarily fast Mach/altitude over the whole "
            "envelope stalls at mu ≈ 1.6. The bank designs one D-K-D controller per overlapping "
            "patch (each certified inside its own box), reduced to 7 states, with the "
            "performance weight raised per patch until the patch's grid points are Level 1 "
            "(--hq-tune). The scheduler node switches patches with hysteresis (the overlap) "
            "and a bumpless handover.",
            f"Peak μ over the patches (reduced controllers, each at its own Wp gain): "
            f"{d['mu_peak']:.4g} ({mu_basis(d.get('mu_evaluation'))}). Full grid, each point "
            f"rated with the patch that serves it: μ peak "
            f"{'—' if a.get('mu_peak') is None else format(a['mu_peak'], '.4g')} "
            f"({mu_basis(a.get('mu_evaluation'))}), {_counts_text(counts)}, stable "
            f"everywhere: {a.get('stable_everywhere')}.", _steady_text(a)],
            [Table(["patch", "box", "mu per iteration", "mu reduced", "Wp gain", "order"], rows),
             _hq_table(a, bank=True)],
            _fig(out / "bank", "step_grid.png", "bank: pitch rate per unit command step q/r [-] "
                 "versus time after the step [s] on the full grid, the patch serving each point "
                 "in its panel title")),
        Section("Bank flights on the nonlinear F-16 over ROS 2 DDS", [
            "Pitch-rate steps from trimmed level flight, scheduler node running the bank."],
            [Table(["Mach", "altitude m", "t1 s", "dq2/dq1", "dt s", "Level", "patch"],
                   flights, [level_class(f[5]) for f in flights])],
            [fig for f in b["flights"] for fig in _fig(
                out / "bank" / f"flight_M{f['mach']:g}_h{f['altitude_m']:.0f}m", "closed_loop.png",
                f"bank flight at M {f['mach']:g} / {f['altitude_m']:.0f} m")]),
    ]


def _counts_text(counts):
    """``{"1": 20, "2": 5, ...}`` as "Level 1: 20, Level 2: 5, ..." (empty levels left out)."""
    return ", ".join(f"Level {k}: {n}" if k != "none" else f"not rated: {n}"
                     for k, n in (counts or {}).items() if n) or "none"


def _box_text(box):
    return ", ".join(f"{k} {lo:.4g}–{hi:.4g}" for k, (lo, hi) in box.items())


def _report_hl20(out, s):
    from lpv_design.problems import hl20_figures
    from lpv_design.report import Section, Table, write_report

    m = s["model"]
    sections = [Section("HL-20 LFT-LPV model (paper 2 pipeline, subsonic approach)", [
        f"Mach grid {m.get('mach_grid')}; order {m.get('order')}."],
        [Table(["block", "kind", "size"], [[b["name"], b["kind"], b["size"]]
                                            for b in m["blocks"]])],
        [(hl20_figures.CAPTIONS[name], p) for name, p in s["figures"].items()])]
    write_report(out / "report.html", "HL-20 LFT/LPV modelling", sections)


def run(args):
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    stages = _Stages()
    t0 = time.perf_counter()
    summary = {"problem": args.problem, "quick": bool(args.quick), "out_dir": str(out),
               "stages": stages.rows}
    runner = _run_f16 if args.problem == "f16" else _run_hl20
    summary.update({k: v for k, v in runner(args, out, stages).items() if k != "stages"})
    summary["total_time_s"] = round(time.perf_counter() - t0, 1)
    summary["files"] = {"report": str(out / "report.html"), "summary": str(out / "summary.json")}
    (out / "summary.json").write_text(json.dumps(_plain(summary), indent=2))
    return {"problem": args.problem, "total_time_s": summary["total_time_s"],
            "stages": stages.rows, **_headline(summary), "files": summary["files"]}


def _headline(s):
    if s["problem"] != "f16":
        return {"model_order": s["model"].get("order")}
    return {"mu_history": s["dkd"]["mu_history"], "controller_order": s["reduce"]["order"],
            "mu_reduced": s["reduce"]["mu_peak_after"],
            "hq_levels": [h["level"] for h in s["analyze"]["hq"]],
            "flight_level": s["flight"]["level"],
            "validation": {"invalidated": s["validation"]["invalidated"],
                           "gamma_max": s["validation"]["gamma_max"]},
            **({"envelope_flight": {"level1_steps": s["envelope_flight"]["level1_steps"],
                                    "rated_steps": s["envelope_flight"]["rated_steps"]}}
               if "envelope_flight" in s else {}),
            **({"bank": {"mu_peak": s["bank"]["design"]["mu_peak"],
                         "level_counts": s["bank"]["analyze"].get("level_counts"),
                         "flight_levels": [f["level"] for f in s["bank"]["flights"]]}}
               if "bank" in s else {})}
