"""Print a summary of an lpv-lft/1 file (model, plant or controller)."""

from __future__ import annotations

from lpv_design.io import read_lft
from lpv_design.summary import lft_summary

NAME = "inspect"


def configure(parser):
    parser.add_argument("file", help="lpv-lft/1 YAML file")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def run(args):
    f = read_lft(args.file)
    out = lft_summary(f.lft, f.kind)
    out["name"] = f.name
    if f.partition:
        out["partition"] = f.partition
    if f.meta:
        out["meta"] = f.meta
    out["well_posed_cond_max"] = f.lft.check_well_posed(points=3) if f.lft.order <= 12 else None
    return out
