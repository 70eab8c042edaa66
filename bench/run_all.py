"""Run every ``bench/*.py`` and print one table: what, ours, baseline, ratio.

Each benchmark module exposes ``rows() -> list[dict]`` with keys ``what``,
``ours``, ``baseline``, ``ratio`` (ours and baseline measured in the same
run). A benchmark that fails is reported as a row with its error, and the
exit status is 1.
"""

from __future__ import annotations

import importlib.util
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _load(path):
    spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def collect(names=None):
    """Rows of every benchmark (or those named), with the module name and its wall time."""
    out, failed = [], False
    for path in sorted(HERE.glob("*.py")):
        if path.name == Path(__file__).name or (names and path.stem not in names):
            continue
        t0 = time.perf_counter()
        try:
            rows = _load(path).rows()
        except Exception as exc:  # report and go on with the other benchmarks
            traceback.print_exc(file=sys.stderr)
            rows = [{"what": f"FAILED: {type(exc).__name__}: {exc}", "ours": "", "baseline": "",
                     "ratio": ""}]
            failed = True
        for r in rows:
            out.append({"bench": path.stem, **r})
        print(f"[bench] {path.stem}: {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return out, failed


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def main(argv=None):
    names = set(argv if argv is not None else sys.argv[1:])
    rows, failed = collect(names or None)
    cols = ["bench", "what", "ours", "baseline", "ratio"]
    table = [[_fmt(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(t[i]) for t in table)) if table else len(c)
              for i, c in enumerate(cols)]
    print(" | ".join(c.ljust(w) for c, w in zip(cols, widths)))
    print("-+-".join("-" * w for w in widths))
    for t in table:
        print(" | ".join(x.ljust(w) for x, w in zip(t, widths)))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
