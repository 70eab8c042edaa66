"""Test helpers for the ROS runtime/nodes: small controller files built by hand.

``pi_controller`` is a gain-scheduled PI pitch-rate controller written as an
LFT with a ``mach`` and an ``altitude`` block (size 1 each):
``elevator = -g(theta) (kp e + ki int e)``, ``e = pitch_rate_cmd - pitch_rate``,
``g = 1 + a_m theta_M + a_h theta_h``. It is *not* the designed controller;
it exists so runtime and node behaviour can be tested independently of the
synthesis. ``random_controller`` is a random well-posed LFT with repeated
blocks and non-zero D_bb (for the frozen-evaluation checks).
"""

from __future__ import annotations

import numpy as np

from lpv_design.io import write_lft
from lpv_design.lft import LFTSystem, Signal
from lpv_design.problems.f16_pitch import scheduling_blocks

INPUTS = (Signal("pitch_rate_cmd", "rad/s"), Signal("pitch_rate", "rad/s"))
OUTPUTS = (Signal("elevator_cmd", "rad"),)


def pi_lft(kp=0.6, ki=3.0, a_m=-0.45, a_h=0.3):
    """LFT of the scheduled PI controller (block channels first)."""
    mach, alt = scheduling_blocks()
    # inputs [w_M, w_h, r, q]; outputs [z_M, z_h, y]; state xi = int (r - q)
    A = np.zeros((1, 1))
    B = np.array([[0.0, 0.0, 1.0, -1.0]])
    # v = kp e + ki xi
    C = np.array([[a_m * ki], [a_h * ki], [-ki]])
    D = np.array([[0.0, 0.0, a_m * kp, -a_m * kp],
                  [0.0, 0.0, a_h * kp, -a_h * kp],
                  [-1.0, -1.0, -kp, kp]])
    return LFTSystem(A, B, C, D, (mach, alt), INPUTS, OUTPUTS, ("xi",))


def pi_gain(theta_m, theta_h, a_m=-0.45, a_h=0.3):
    return 1.0 + a_m * theta_m + a_h * theta_h


def write_pi_controller(path, trim=None, **kw):
    return write_lft(path, pi_lft(**kw), kind="controller", name="test_pi", trim=trim,
                     meta={"created_by": "tests/_ros_fixtures.py"})


def random_lft(seed=0, n=4, sizes=(2, 1), dbb_scale=0.3):
    rng = np.random.default_rng(seed)
    mach, alt = scheduling_blocks()
    blocks = (mach.with_size(sizes[0]), alt.with_size(sizes[1]))
    nb = sum(sizes)
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    B = rng.standard_normal((n, nb + 2))
    C = rng.standard_normal((nb + 1, n))
    D = rng.standard_normal((nb + 1, nb + 2))
    D[:nb, :nb] *= dbb_scale / max(1.0, np.linalg.norm(D[:nb, :nb], 2))
    return LFTSystem(A, B, C, D, blocks, INPUTS, OUTPUTS)


def trim_table():
    """A trim schedule over (mach, altitude): elevator = -0.02 - 0.03 (M - 0.6) + 1e-6 h."""
    mg = [0.4, 0.6, 0.8]
    hg = [1524.0, 4572.0, 7620.0]
    vals = [[-0.02 - 0.03 * (m - 0.6) + 1e-6 * h for h in hg] for m in mg]
    return {"parameters": ["mach", "altitude"], "grid": [mg, hg], "values": {"elevator_cmd": vals}}


def square_csv(path, amplitude, period, t_end, t0=1.0):
    """Write a square-wave pitch-rate command profile (``t, q_cmd`` CSV, 5 ms edges).

    Returns the edge times, s.
    """
    rows, level, t, edges = ["t, q_cmd", "0.0, 0.0"], 0.0, t0, []
    while t < t_end:
        rows.append(f"{t - 0.005!r}, {level!r}")
        level = amplitude if level == 0.0 else 0.0
        rows.append(f"{t!r}, {level!r}")
        edges.append(t)
        t += period
    path.write_text("\n".join(rows) + "\n")
    return edges


def fc(mach, altitude_m):
    """Scheduling values of the F-16 test controllers: ``{"mach": M, "altitude": h [m]}``."""
    return {"mach": mach, "altitude": altitude_m}


def rename_blocks(source, out_path, renames, meta=None):
    """Copy an ``lpv-lft/1`` file with scheduling blocks renamed and re-expressed in other units.

    ``renames`` maps an old block name to ``(new_name, new_units)``; ``center`` and
    ``half_range`` (and the trim-schedule grid of that block) are converted through SI
    (:mod:`lpv_design.units`), so the normalised theta -- hence every matrix -- is unchanged:
    the same controller or model, told in other names and units.
    """
    from dataclasses import replace

    from lpv_design.io import read_lft
    from lpv_design.units import si_to_units_factor

    lf = read_lft(source)
    factor = {}                       # old name -> new-units value per old-units value
    blocks = []
    for b in lf.lft.blocks:
        if b.name in renames:
            name, units = renames[b.name]
            f = si_to_units_factor(units) / si_to_units_factor(b.units)
            factor[b.name] = f
            b = replace(b, name=name, units=units, center=b.center * f,
                        half_range=b.half_range * f)
        blocks.append(b)
    lft = lf.lft
    new = LFTSystem(lft.A, lft.B, lft.C, lft.D, tuple(blocks), lft.inputs, lft.outputs,
                    lft.states, lft.dt)
    trim = None
    if lf.trim is not None:
        trim = dict(lf.trim)
        trim["parameters"] = [renames.get(p, (p,))[0] for p in lf.trim["parameters"]]
        trim["grid"] = [[v * factor.get(p, 1.0) for v in axis]
                        for p, axis in zip(lf.trim["parameters"], lf.trim["grid"])]
    return write_lft(out_path, new, kind=lf.kind, name=lf.name + "_renamed", trim=trim,
                     meta={**lf.meta, **(meta or {})})
