"""The demo-flight validation figures of docs/validation.md, measured on a demo's recording.

``python bench/demo_validation.py [--demo build/demo]`` reads the products of a full
``lpv-design demo`` (``flight_bag/``, ``validation_model.yaml``, ``f16_nonlinear_model.yaml``,
``summary.json``) and judges, with ``lpv-design validate --model FILE --bag BAG`` and no
other option, the models of docs/validation.md "Why the design model fails the real test":
the design model and the plant's own linearisation with a real ``elevator_eff`` block, the
demo's own hypothesis (complex input block bounded by W_u) and the wrong models made from it
(control power × k, extra input delay). Writes docs/validation_demo.md; docs/validation.md
quotes no demo-flight figure that this file does not hold (tests/test_doc_numbers.py).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "validation_demo.md"
POINT = (0.6, 4572.0)
#: (control power × k, extra delay in 10 ms samples) of the wrong models
WRONG = ((0.1, 0), (0.5, 0), (0.8, 0), (0.9, 0), (1.1, 0), (1.25, 0), (1.5, 0), (3.0, 0),
         (10.0, 0), (-1.0, 0), (1.0, 3), (1.0, 5), (1.0, 8))


def frequency_response(model, f_hz):
    """``G(e^{jωdt})`` of a discrete validation model's physical channel, its block at 0."""
    c = model.close({b.name: 0.0 for b in model.blocks})
    z = np.exp(2j * np.pi * np.asarray(f_hz) * model.dt)
    n = c.A.shape[0]
    return np.array([(c.C @ np.linalg.solve(zk * np.eye(n) - c.A, c.B) + c.D)[0, 0] for zk in z])


def compare(model, reference, f_hz):
    """``[(f, gain change %, phase change deg)]`` of ``model`` against ``reference``."""
    r = frequency_response(model, f_hz) / frequency_response(reference, f_hz)
    return [(float(f), float(100 * (abs(x) - 1)), float(np.degrees(np.angle(x))))
            for f, x in zip(f_hz, r)]


def _result(res):
    return {"gamma_max": res["gamma_max"], "invalidated": res["invalidated"],
            "worst_frequency_rad_s": res["worst_frequency_rad_s"],
            "gamma_complex": res.get("gamma_complex_relaxation_max"), "method": res["method"]}


def measure(demo):
    """Every validation of the doc on ``demo``'s recording (dict of results)."""
    from lpv_design.io import read_lft, write_lft
    from lpv_design.problems.validation_cases import (MATRIX, linearised_f16_model,
                                                      matrix_model, with_input_change)
    from sim_nodes.validation_flights import (FREQS, TOLERANCE, flight_condition, validate,
                                              write_model)

    demo = Path(demo)
    bag = demo / "flight_bag"
    mean = flight_condition(bag)
    summary = json.loads((demo / "summary.json").read_text())
    out = {"mean_condition": mean,
           "live_validator": summary["flight"]["validation_flight"]["validator"]}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        frozen = read_lft(demo / "f16_nonlinear_model.yaml").lft.evaluate(
            {"mach": POINT[0], "altitude": POINT[1]})
        design = linearised_f16_model(airframe=(np.asarray(frozen.A), np.asarray(frozen.B)),
                                      sensor_corner=100.0)
        path = write_lft(tmp / "design_real.yaml", design, kind="plant", name="design_real",
                         bounds={"elevator_eff": 0.2},
                         validation={"operating_point": {"mach": POINT[0],
                                                         "altitude": POINT[1]},
                                     "operating_tolerance": dict(TOLERANCE)})
        out["design_model_real"] = _result(validate(path, bag)) | {"bound": 0.2}
        lines = np.asarray(FREQS)
        at_point, at_mean = (matrix_model(MATRIX[0], *c) for c in (POINT, mean))
        out["design_vs_linearisation"] = compare(design, at_point, lines)
        out["point_vs_mean"] = compare(at_point, at_mean, lines)
        for key, cond in (("linearisation_at_point", POINT), ("linearisation_at_mean", mean)):
            path = write_model(MATRIX[0], cond, tmp / f"{key}.yaml", bound=0.1)
            out[key] = _result(validate(path, bag)) | {"bound": 0.1}
        hyp = demo / "validation_model.yaml"
        out["hypothesis"] = _result(validate(hyp, bag))
        mf = read_lft(hyp)
        out["wrong"] = []
        for k, delay in WRONG:
            path = write_lft(tmp / f"w{k}_{delay}.yaml", with_input_change(mf.lft, k, delay),
                             kind="plant", name="wrong", bounds=mf.bounds,
                             validation=mf.validation)
            out["wrong"].append({"k": k, "delay_ms": 10 * delay}
                                | _result(validate(path, bag)))
    return out


def _wrong_label(w):
    return f"+{w['delay_ms']} ms" if w["delay_ms"] else f"{w['k']:g}".replace("-", "−")


def write_doc(m, path=DOC, demo="build/demo"):
    """docs/validation_demo.md from :func:`measure`'s result."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                            capture_output=True).stdout.strip() or "unknown"
    mach, alt = m["mean_condition"]
    live = m["live_validator"]
    h = m["hypothesis"]

    def row(label, r):
        mark = "**" if r["invalidated"] else ""
        return (f"| {label} | {r['bound']:g} | {mark}{r['gamma_max']:.3f}{mark} at "
                f"{r['worst_frequency_rad_s']:.3g} rad/s | {r['gamma_complex']:.3f} |")

    lines = ["# Validation of the demo's flight (generated)", "",
             f"Generated by `python bench/demo_validation.py --demo {demo}` (code of commit "
             f"{commit} or later) on the recording of a full `lpv-design demo --bank none`; "
             "every figure is `lpv-design validate --model FILE --bag flight_bag --json` with "
             "no other option. Bold = invalidated.", "",
             f"Flight: mean M {mach:.4f} / {alt:.0f} m. The demo's own hypothesis "
             f"(`validation_model.yaml`: complex input block bounded by W_u): "
             f"{'invalidated' if h['invalidated'] else 'not invalidated'}, γ_max "
             f"{h['gamma_max']:.3f} at {h['worst_frequency_rad_s']:.3g} rad/s; live validator "
             f"{live['verdict']}, γ_max {live['gamma_max']:.3f}.", "",
             "| model (real `elevator_eff` block) | bound | γ_max (real) at | complex relaxation |",
             "|---|---|---|---|",
             row("design model (2-state short-period LPV fit) frozen at M 0.6 / 4572 m",
                 m["design_model_real"]),
             row("plant's own linearisation (7 states) at M 0.6 / 4572 m",
                 m["linearisation_at_point"]),
             row("plant's own linearisation at the flight's mean condition",
                 m["linearisation_at_mean"]), "",
             "Frequency responses (block at 0) on the flight's lines, gain change / phase "
             "change:", "",
             "| f, Hz | " + " | ".join(f"{f:g}" for f, _, _ in m["design_vs_linearisation"])
             + " |", "|---|" + "---|" * len(m["design_vs_linearisation"]),
             "| design model vs linearisation, both at M 0.6 / 4572 m | " + " | ".join(
                 f"{g:+.1f} % / {p:+.1f}°" for _, g, p in m["design_vs_linearisation"]) + " |",
             "| linearisation at M 0.6 / 4572 m vs at the flight's mean | " + " | ".join(
                 f"{g:+.1f} % / {p:+.1f}°" for _, g, p in m["point_vs_mean"]) + " |", "",
             "Models made from the hypothesis with the control power × k or an extra input "
             "delay:", "",
             "| k | " + " | ".join(_wrong_label(w) for w in m["wrong"]) + " |",
             "|---|" + "---|" * len(m["wrong"]),
             "| γ_max | " + " | ".join(
                 ("**{:#.3g}**" if w["invalidated"] else "{:#.3g}").format(w["gamma_max"])
                 for w in m["wrong"]) + " |"]
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--demo", default="build/demo", help="products of a full lpv-design demo")
    ap.add_argument("--out", default=str(DOC), help="markdown file to write")
    args = ap.parse_args(argv)
    m = measure(args.demo)
    Path(args.demo, "demo_validation.json").write_text(json.dumps(m, indent=1))
    print(write_doc(m, args.out, args.demo))


if __name__ == "__main__":
    main()
