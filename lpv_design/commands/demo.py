"""Run the end-to-end demo pipeline and write its products under build/demo/.

Each stage prints what it did and how long it took; the summary is also
written to ``build/demo/summary.json``.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from lpv_design.io import write_lft
from lpv_design.summary import lft_summary

NAME = "demo"


def configure(parser):
    parser.add_argument("--out-dir", default="build/demo", help="where the products go")
    parser.add_argument("--quick", action="store_true", help="reduced version (< 2 minutes)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _stage(summary, name, func):
    print(f"[demo] {name} ...", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    result = func()
    elapsed = time.perf_counter() - t0
    summary["stages"].append({"stage": name, "seconds": round(elapsed, 3)})
    print(f"[demo] {name}: {elapsed:.2f} s", file=sys.stderr, flush=True)
    return result


def run(args):
    from lpv_design.problems import f16_pitch

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"out_dir": str(out), "quick": bool(args.quick), "stages": []}
    t0 = time.perf_counter()

    model = _stage(summary, "F-16 paper LPV model", f16_pitch.paper_lpv_model)
    model_file = out / "f16_paper_model.yaml"
    write_lft(model_file, model, name="f16_paper", meta={"created_by": "lpv-design demo"})
    summary["model"] = {**lft_summary(model, "model"), "file": str(model_file),
                        "max_eval_error": f16_pitch.max_eval_error(model)}

    summary["total_seconds"] = round(time.perf_counter() - t0, 3)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    return summary
