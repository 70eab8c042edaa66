"""Plain-dictionary summaries of LFT systems (for the CLI, the report and the docs)."""

from __future__ import annotations

from lpv_design.lft import LFTSystem


def lft_summary(lft: LFTSystem, kind: str) -> dict:
    """``{"kind", "states", "inputs", "outputs", "blocks", "order", "sample_time_s"}`` of ``lft``
    (``sample_time_s`` None: continuous time)."""
    blocks = []
    for b in lft.blocks:
        entry = {"name": b.name, "kind": b.kind,
                 "size": b.size if b.kind != "complex_full" else list(b.shape)}
        if b.is_scheduling:
            entry.update(center=b.center, half_range=b.half_range, units=b.units)
        blocks.append(entry)
    return {
        "kind": kind,
        "states": list(lft.states),
        "inputs": [{"name": s.name, "units": s.units} for s in lft.inputs],
        "outputs": [{"name": s.name, "units": s.units} for s in lft.outputs],
        "blocks": blocks,
        "order": lft.order,
        "sample_time_s": None if lft.dt is None else float(lft.dt),
    }
