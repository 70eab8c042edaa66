"""HL-20 robust D-K-D over the Mach fit orders (docs/hl20.md "Robust design"; generated doc).

For each Mach fit order the shipped problem ``params/problems/hl20-robust.yaml`` is
copied with ``model.options.fit_order`` set to that order (into the work directory),
then ``lpv-design dkd --problem FILE`` and ``lpv-design analyze --controller K.yaml``
run in this process. One row per order goes to docs/hl20_dkd_results.md: the design
LFT's size, the μ history (upper; sampled lower bound on the true repeated-real
structure), γ, the design time and the closed-loop pitch-rate step metrics there (``analyze --no-mu``: the robust μ is the
design's, on its 3 frozen Mach points). ``--from-json DIR`` rewrites the
doc from a previous run's JSON files without designing.

    python bench/hl20_dkd.py [--orders 2 3 4 5] [--iterations 2] [--omega-points 37] \\
        [--work build/hl20_dkd]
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

import yaml

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "hl20_dkd_results.md"
PROBLEM = ROOT / "params" / "problems" / "hl20-robust.yaml"


def _cli(argv):
    """Run ``lpv-design argv --json`` in-process; (exit code, JSON result)."""
    from lpv_design.cli import main

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main([*argv, "--json"])
    return rc, json.loads(buf.getvalue())


def problem_for_order(order, work):
    """The shipped problem with ``fit_order = order``, written into ``work``; its path."""
    d = yaml.safe_load(PROBLEM.read_text())
    d["model"]["options"]["fit_order"] = int(order)
    d["name"] = f"hl20-robust-fit{order}"
    d["weights"] = str((PROBLEM.parent / d["weights"]).resolve())
    p = Path(work) / f"hl20-robust-fit{order}.yaml"
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def lft_size(problem_path):
    """Design model and weighted plant sizes for one problem file."""
    from lpv_design.problems.design_sources import sources_from_problem

    src = sources_from_problem(str(problem_path))
    m, plant = src.model, src.plant()
    return {"model_states": m.nstates,
            "mach": sum(b.size for b in m.blocks if b.is_scheduling),
            "delta_channels": sum(b.size for b in m.blocks if not b.is_scheduling),
            "delta_blocks": {b.name: b.size for b in m.blocks if not b.is_scheduling},
            "plant_states": plant.lft.nstates}


def run_order(order, work, dkd_opts):
    """Design and analyse one fit order; the JSON row (also written to work)."""
    work = Path(work)
    prob = problem_for_order(order, work)
    k = str(work / f"k_fit{order}.yaml")
    dkd_argv = ["dkd", "--problem", str(prob), *dkd_opts, "--out", k]
    an_argv = ["analyze", "--controller", k, "--no-mu", "--check-grid", "0"]
    t0 = time.perf_counter()
    _, d = _cli(dkd_argv)
    t1 = time.perf_counter()
    _, a = _cli(an_argv)
    t2 = time.perf_counter()
    row = {"order": order, "size": lft_size(prob), "dkd": d, "analyze": a,
           "commands": ["lpv-design " + " ".join(dkd_argv), "lpv-design " + " ".join(an_argv)],
           "design_time_s": t1 - t0, "analyze_time_s": t2 - t1}
    (work / f"fit{order}.json").write_text(json.dumps(row, indent=1))
    return row


def _fmt(x, f="{:.3g}"):
    return "–" if x is None else f.format(x)


def table(rows):
    """Markdown table lines of the rows."""
    out = ["| Mach fit order | Mach reps | Δ channels | plant states | μ per iteration "
           "(upper) | best μ upper / sampled lower | γ (best it.) | controller states | "
           "design time [s] | Level 1/2/3 | t1 [s] | dq2/dq1 max | steady error max |",
           "|" + "---|" * 13]
    for r in rows:
        d, a, s = r["dkd"], r["analyze"], r["size"]
        b = d["best_iteration"] - 1
        hq = a["hq"]
        lv = [h["level"] for h in hq]
        t1 = [h["t1_s"] for h in hq if h.get("t1_s") is not None]
        ratio = [h["dq2_dq1"] for h in hq if h.get("dq2_dq1") is not None]
        err = [abs(1 - h["q_ss"]) for h in hq if h.get("q_ss") is not None]
        out.append(
            f"| {r['order']} | {s['mach']} | {s['delta_channels']} | {s['plant_states']} | "
            f"{' → '.join(_fmt(m, '{:.4g}') for m in d['mu_history'])} | "
            f"{d['mu_history'][b]:.4g} / {d['mu_lower_history'][b]:.4g} | "
            f"{d['gamma_history'][b]:.4g} | {d['order']} | {r['design_time_s']:.0f} | "
            f"{lv.count(1)}/{lv.count(2)}/{lv.count(3)} | "
            f"{_fmt(min(t1) if t1 else None)}–{_fmt(max(t1) if t1 else None)} | "
            f"{_fmt(max(ratio) if ratio else None)} | {_fmt(max(err) if err else None)} |")
    return out


def write_doc(rows, path=DOC):
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                            capture_output=True).stdout.strip()
    lines = ["# HL-20 robust D-K-D over the Mach fit order (generated)", "",
             f"Written by `python bench/hl20_dkd.py` at commit {commit} on "
             f"{time.strftime('%Y-%m-%d', time.gmtime())}; do not edit by hand. Method and "
             "reading: docs/hl20.md \"Robust design\".", ""]
    lines += table(rows)
    lines += ["", "Stop reasons:", ""]
    lines += [f"* order {r['order']}: {r['dkd']['stop_reason'][:400]}" for r in rows]
    lines += ["", "Commands (each row):", ""]
    for r in rows:
        lines += [f"* order {r['order']}: `{r['commands'][0]}`; `{r['commands'][1]}`"]
    lines += ["", "Frozen-loop step metrics per Mach (t1 [s], dq2/dq1, Δt [s], level, q_ss):", ""]
    for r in rows:
        pts = "; ".join(f"M {h['mach']:.2f}: {_fmt(h.get('t1_s'))}, {_fmt(h.get('dq2_dq1'))}, "
                        f"{_fmt(h.get('delta_t_s'))}, L{h['level']}, {_fmt(h.get('q_ss'), '{:.4f}')}"
                        for h in r["analyze"]["hq"])
        lines += [f"* order {r['order']}: {pts}"]
    missing = [o for o in (2, 3, 4, 5) if o not in {r["order"] for r in rows}]
    if missing:
        lines += ["", f"Not measured in this run: Mach fit order(s) {missing}."]
    path.write_text("\n".join(lines).replace(str(ROOT) + "/", "") + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--orders", type=int, nargs="+", default=[2, 3, 4, 5])
    ap.add_argument("--iterations", type=int, default=2)
    ap.add_argument("--omega-points", type=int, default=37)
    ap.add_argument("--work", default=str(ROOT / "build" / "hl20_dkd"))
    ap.add_argument("--from-json", action="store_true",
                    help="rewrite the doc from WORK/fit*.json without designing")
    args = ap.parse_args(argv)
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    rows = []
    for o in args.orders:
        if args.from_json:
            rows.append(json.loads((work / f"fit{o}.json").read_text()))
            continue
        opts = ["--iterations", str(args.iterations), "--omega-points", str(args.omega_points),
                "--fit-order", "0", "--retry-damped"]
        rows.append(run_order(o, work, opts))
        print(f"order {o}: mu {rows[-1]['dkd']['mu_history']}", file=sys.stderr, flush=True)
    write_doc(rows)
    print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
