"""The controller-bank results of docs/bank.md, measured by running the commands (generated doc).

Each case runs ``lpv-design bank`` (F-16, ``params/f16_weights_dkd.yaml``, overlap 0.1,
3 D-K-D iterations, 7 states unless the case says otherwise), then ``analyze`` of the bank
on the 5 × 5 grid (μ with the nominal Wp) and, for the tuned banks, the 9 × 9 off-grid
check (``bank_grid_analysis``, M 0.4:0.05:0.8 × h 5000:2500:25000 ft, 81 points containing
the 25), in this process. The measured rows are kept in ``build/bank_results/<case>.json``;
docs/bank_results.md is written from every case measured so far, so the cases can be run
one at a time::

    python bench/bank_results.py --cases paper-2x2,paper-3x3   # measure, then write the doc
    python bench/bank_results.py --write                       # rewrite from the kept rows

docs/bank.md quotes no bank result that docs/bank_results.md does not hold
(tests/test_doc_numbers.py).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "bank_results.md"
KEPT = ROOT / "build" / "bank_results"
W = ["--weights", "params/f16_weights_dkd.yaml"]
COMMON = ["--overlap", "0.1", "--iterations", "3"]

#: name -> (label, model: "paper" or "nonlinear", bank options, 9x9 check)
CASES = {
    "paper-2x2": ("paper model, 2x2, untuned", "paper", ["--patches", "2x2", "--order", "7"],
                  False),
    "paper-3x3": ("paper model, 3x3, untuned", "paper", ["--patches", "3x3", "--order", "7"],
                  False),
    "paper-2x2-tuned": ("paper model, 2x2, HQ-tuned (the README's command)", "paper",
                        ["--patches", "2x2", "--order", "7", "--hq-tune"], True),
    "paper-2x2-tuned-78": ("paper model, 2x2, HQ-tuned at 7 and 8 states", "paper",
                           ["--patches", "2x2", "--order", "7", "--hq-tune",
                            "--tune-orders", "7,8"], True),
    "nonlinear-2x2-tuned": ("nonlinear-fit model, 2x2, HQ-tuned", "nonlinear",
                            ["--patches", "2x2", "--order", "7", "--hq-tune"], True),
    "nonlinear-3x3-tuned": ("nonlinear-fit model, 3x3, HQ-tuned", "nonlinear",
                            ["--patches", "3x3", "--order", "7", "--hq-tune"], True),
    "paper-3x3-tuned": ("paper model, 3x3, HQ-tuned", "paper",
                        ["--patches", "3x3", "--order", "7", "--hq-tune"], True),
}


def _cli(argv):
    """``lpv-design argv --json`` in this process: its JSON result."""
    from lpv_design.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([*argv, "--json"])
    if rc != 0:
        raise SystemExit(f"lpv-design {' '.join(argv)}: exit {rc}")
    return json.loads(buf.getvalue())


def model_options(model, work):
    """The options that select the aircraft model (the nonlinear fit is built into ``work``)."""
    if model == "paper":
        return ["--problem", "f16-paper"]
    path = Path(work) / "f16_nonlinear.yaml"
    if not path.exists():
        _cli(["model", "f16-nonlinear", "--out", str(path)])
    return ["--model", str(path)]


def check_grid_levels(bank_file, model_opts):
    """Level counts of the 9 × 9 off-grid check (81 points) of a bank."""
    from lpv_design.bank import read_bank
    from lpv_design.io import read_lft
    from lpv_design.problems.design_sources import sources_from_problem
    from lpv_design.synthesis.bank_design import bank_grid_analysis

    src = sources_from_problem("f16-paper", weights_file=str(ROOT / W[1]))
    model = read_lft(model_opts[1]).lft if model_opts[0] == "--model" else src.model
    res = bank_grid_analysis(read_bank(bank_file), model, src.weights,
                             np.linspace(0.4, 0.8, 9), np.linspace(5000.0, 25000.0, 9), mu=False)
    counts = {"1": 0, "2": 0, "3": 0, "none": 0}
    for hq, _ in res["points"]:
        level = hq.as_dict()["level"]
        counts["none" if level is None else str(level)] += 1
    return counts


def run_case(name, work, workers=None):
    """Bank, analyze (and the 9 × 9 check) of one case: the kept row."""
    label, model, opts, nine = CASES[name]
    mo = model_options(model, work)
    out = Path(work) / name
    par = ["--workers", str(workers)] if workers else []
    t0 = time.perf_counter()
    b = _cli(["bank", *mo, *W, *COMMON, *opts, "--out", str(out), *par])
    t_bank = time.perf_counter() - t0
    a = _cli(["analyze", "--controller", str(out / "bank.yaml"), *W,
              *(mo if model == "nonlinear" else [])])
    patches = [{k: p.get(k) for k in ("name", "box", "mu_history", "mu_full", "mu_reduced",
                                      "gamma", "order", "order_full", "reduction_method",
                                      "wp_gain", "tune_reason")}
               | {"tries": [{k: t.get(k) for k in ("gain", "mu_reduced", "n_level1", "n_points",
                                                   "error")} for t in p.get("tries") or []]}
               for p in b["patches"]]
    return {"case": name, "label": label, "command": "lpv-design bank " + " ".join(
                [*(["--problem", "f16-paper"] if model == "paper" else ["--model", "nl.yaml"]),
                 *W, *COMMON, *opts]),
            "patches": patches, "mu_peak_design": b["mu_peak"],
            "analyze": {"mu_peak": a["mu_peak"], "mu_peak_at": a["mu_peak_at"],
                        "level_counts": a["level_counts"], "stable": a["stable_everywhere"],
                        "misses": [{k: m.get(k) for k in ("mach", "altitude_m", "level",
                                                          "failed")} for m in a["misses"]]},
            "check_levels": check_grid_levels(out / "bank.yaml", mo) if nine else None,
            "times_s": {"bank": t_bank}, "workers": workers}


def _levels(c):
    return f"{c['1']} / {c['2']} / {c['3']}" + (f" ({c['none']} not rated)" if c["none"] else "")


def _box(box):
    m, h = box["mach"], box["altitude_m"]
    return f"M {m[0]:.3f}–{m[1]:.3f}, h {h[0]:.0f}–{h[1]:.0f} m"


def _try(t):
    if t.get("error"):
        return f"g {t['gain']:g}: failed"
    return f"g {t['gain']:g}: {t['mu_reduced']:.3f} ({t['n_level1']}/{t['n_points']})"


def _where(at):
    return f"{at.get('patch')}, M {at['mach']:.2f} / {at['altitude_m']:.0f} m"


def write_doc(rows, path=DOC):
    """docs/bank_results.md from the kept rows (in the order of CASES)."""
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                            capture_output=True).stdout.strip() or "unknown"
    lines = ["# Controller-bank results (generated)", "",
             f"Generated by `python bench/bank_results.py` (code of commit {commit} or later; "
             "each case's command below, then `lpv-design analyze --controller DIR/bank.yaml "
             "--weights params/f16_weights_dkd.yaml`). μ = robust-performance upper bound "
             "(lower = upper to 1e-9 for this structure); patch μ = max over the patch's "
             "3 × 3 frozen grid at g·Wp (g = 1 untuned); analyze μ = max over the 25 points "
             "of the 5 × 5 grid M {0.4…0.8} × h {5000…25000 ft} with the nominal Wp, each "
             "point with the patch the switching rule selects. Levels = Level 1 / 2 / 3 point "
             "counts; 9 × 9 = off-grid check on M 0.4:0.05:0.8 × h 5000:2500:25000 ft "
             "(81 points). Times: the `bank` command's wall clock on 2 cores shared with "
             "other jobs (they vary with the load).", "",
             "| case | command | max patch μ | analyze μ (where) | Levels 5 × 5 | "
             "Levels 9 × 9 | stable | bank, s |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a = r["analyze"]
        nine = "–" if r["check_levels"] is None else _levels(r["check_levels"])
        lines.append(f"| {r['label']} | `{r['command']}` | {r['mu_peak_design']:.3f} | "
                     f"{a['mu_peak']:.3f} ({_where(a['mu_peak_at'])}) | "
                     f"{_levels(a['level_counts'])} | {nine} | "
                     f"{'all' if a['stable'] else 'NO'} | {r['times_s']['bank']:.0f} |")
    for r in rows:
        lines += ["", f"## {r['label']}", "",
                  "| patch | box | μ history | γ | states | g | patch μ | tries: g: μ "
                  "(Level 1 / assigned points) |", "|---|---|---|---|---|---|---|---|"]
        for p in r["patches"]:
            hist = " → ".join(f"{m:.3f}" for m in p["mu_history"])
            tries = "; ".join(_try(t) for t in p["tries"]) or "–"
            lines.append(f"| {p['name']} | {_box(p['box'])} | {hist} | {p['gamma']:.3f} | "
                         f"{p['order_full']} → {p['order']} ({p['reduction_method']}) | "
                         f"{p['wp_gain']:g} | {p['mu_reduced']:.3f} | {tries} |")
        miss = [f"M {m['mach']:.2f} / {m['altitude_m']:.0f} m: Level {m['level']}, "
                + ", ".join(f"{f['criterion']} {f['value']:.4g} vs {f['limit']:.4g}"
                            for f in m["failed"]) for m in r["analyze"]["misses"]]
        lines += ["", "analyze misses: " + ("; ".join(miss) if miss else "none") + "."]
    Path(path).write_text("\n".join(lines) + "\n")
    return path


def kept_rows():
    """The measured rows in ``build/bank_results`` (order of CASES)."""
    return [json.loads((KEPT / f"{n}.json").read_text()) for n in CASES
            if (KEPT / f"{n}.json").exists()]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="", help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--workers", type=int, default=None, help="bank --workers N")
    ap.add_argument("--write", action="store_true", help="only rewrite the doc")
    ap.add_argument("--out", default=str(DOC), help="markdown file to write")
    args = ap.parse_args(argv)
    KEPT.mkdir(parents=True, exist_ok=True)
    for name in filter(None, args.cases.split(",")):
        if name not in CASES:
            ap.error(f"--cases: unknown case {name!r}; cases are {', '.join(CASES)}")
        row = run_case(name, KEPT, args.workers)
        (KEPT / f"{name}.json").write_text(json.dumps(row, indent=1))
        print(json.dumps(row), file=sys.stderr)
    print(write_doc(kept_rows(), args.out))


if __name__ == "__main__":
    main()
