"""μ with repeated real scalar blocks (``δ I_r``, r > 1): a fast upper bound and a sampled lower bound.

The exact D-G LMI of :mod:`lpv_design.synthesis.mu_upper` handles repeated real
scalars with full ``D_i`` and ``G_i``, but costs minutes per matrix at the sizes of
an HL-20 closed loop (11 Δ channels, 3 repeated real blocks). Two cheaper bounds:

* **Upper**: split every repeated real scalar ``δ I_r`` into ``r`` independent
  real scalars ``diag(δ_1, ..., δ_r)``. The split set contains the repeated
  one, so its μ bounds the repeated μ from above; the split structure has only
  1x1 scalar blocks, so SLICOT ab13md's mixed (real/complex) D-G bound applies.
  (:func:`split_repeated_real`)
* **Lower**: close the real blocks at sampled values ``δ_R = t v`` (``v`` on the
  vertices of ``[-1, 1]^n_r`` and random interior directions, each scalar
  repeated as in the structure), then bound the complex remainder
  ``Fu(M, δ_R)`` from below: ``μ(M) >= min(1/t, μ_lower(Fu(M, δ_R)))``
  (a destabilising complex part of norm ``1/μ_C`` together with ``δ_R`` of norm
  ``t``; ``1/t`` when ``I - M_11 δ_R`` is singular). (:func:`sampled_lower_bound`)
"""

from __future__ import annotations

import numpy as np

from lpv_design.errors import SynthesisError
from lpv_design.synthesis.mu import mu_bounds
from lpv_design.synthesis.mu_structures import MuBlock, as_blocks

__all__ = ["split_repeated_real", "has_repeated_real", "sampled_lower_bound"]


def has_repeated_real(blocks) -> bool:
    """True when some block is a real scalar repeated more than once."""
    return any(b.kind == "real_scalar" and b.size > 1 for b in as_blocks(blocks))


def split_repeated_real(blocks):
    """Replace every repeated real scalar ``δ I_r`` by ``r`` independent 1x1 real scalars.

    Channel order is unchanged (block ``i``'s ``r`` channels become ``r``
    consecutive 1x1 blocks), so the same matrix ``M`` is analysed.

    Parameters
    ----------
    blocks : block specs (see :func:`lpv_design.synthesis.mu_structures.as_blocks`)

    Returns
    -------
    split : tuple of MuBlock
    owner : tuple of int
        For each block of ``split``, the index of the block of ``blocks`` it comes from.
    """
    out, owner = [], []
    for i, b in enumerate(as_blocks(blocks)):
        if b.kind == "real_scalar" and b.size > 1:
            out += [MuBlock("real_scalar", 1)] * b.size
            owner += [i] * b.size
        else:
            out.append(b)
            owner.append(i)
    return tuple(out), tuple(owner)


def _directions(n_real, n_random, rng):
    """Vertices of ``[-1, 1]^n`` (all if ``2^n <= 256``, else random ones) and random
    interior directions scaled to ``max |v_i| = 1``."""
    if n_real == 0:
        return np.zeros((1, 0))
    if 2 ** n_real <= 256:
        grids = np.meshgrid(*([[-1.0, 1.0]] * n_real), indexing="ij")
        vert = np.stack([g.ravel() for g in grids], axis=1)
    else:
        vert = rng.choice([-1.0, 1.0], size=(256, n_real))
    inner = rng.uniform(-1.0, 1.0, size=(n_random, n_real)) if n_real > 1 else vert[:0]
    inner /= np.max(np.abs(inner), axis=1, keepdims=True) if inner.size else 1.0
    return np.vstack([vert, inner])


def sampled_lower_bound(M, blocks, upper, n_random=16, n_t=16, seed=0):
    """Lower bound of μ by closing the real scalar blocks at sampled values.

    Parameters
    ----------
    M : ndarray, shape (p, m), complex
    blocks : block specs; real scalar blocks (repeated or not) are sampled, the
        remaining (complex) blocks are bounded by :func:`lpv_design.synthesis.mu.mu_bounds`'s
        lower bound.
    upper : float
        A μ upper bound; the scale ``t`` of the real part is scanned over
        ``(0, 1.5 / upper]`` (the bound ``min(1/t, ·)`` cannot exceed ``upper``).
    n_random : int
        Random interior directions besides the vertices (none with one real block).
    n_t : int
        Scales ``t`` per direction.
    seed : int
        ``numpy.random.default_rng`` seed.

    Returns
    -------
    lower : float
    delta_real : dict
        ``{"t": t, "v": v}`` of the best sample (``v`` per real block).

    Raises
    ------
    SynthesisError
        When the structure has no complex block (nothing to close the remainder
        with; use :func:`lpv_design.synthesis.mu.mu_bounds`).
    """
    bl = as_blocks(blocks)
    M = np.asarray(M, complex)
    rin, rout, cin, cout, cblocks, rsizes = [], [], [], [], [], []
    i0 = o0 = 0
    for b in bl:
        ii = list(range(i0, i0 + b.n_in))
        oo = list(range(o0, o0 + b.n_out))
        if b.kind == "real_scalar":
            rin += ii
            rout += oo
            rsizes.append(b.size)
        else:
            cin += ii
            cout += oo
            cblocks.append(b)
        i0 += b.n_in
        o0 += b.n_out
    if not cblocks:
        raise SynthesisError("sampled_lower_bound: the structure has no complex block")
    M11 = M[np.ix_(rout, rin)]
    M12 = M[np.ix_(rout, cin)]
    M21 = M[np.ix_(cout, rin)]
    M22 = M[np.ix_(cout, cin)]
    nr = len(rsizes)
    rng = np.random.default_rng(seed)
    best, arg = 0.0, {"t": 0.0, "v": [0.0] * nr}
    if not np.isfinite(upper) or upper <= 0:
        return best, arg
    ts = np.linspace(1.5 / upper / n_t, 1.5 / upper, n_t)
    for v in _directions(nr, n_random, rng):
        dvec = np.repeat(v, rsizes)
        for t in ts:
            if 1.0 / t <= best:
                break
            Dr = t * np.diag(dvec)
            Q = np.eye(len(rin)) - Dr @ M11 if nr else np.eye(0)
            if nr and np.linalg.cond(Q) > 1e12:
                val = 1.0 / t
            else:
                # z_C = [M22 + M21 (I - D_R M11)^-1 D_R M12] w_C
                Mc = M22 + (M21 @ np.linalg.solve(Q, Dr @ M12) if nr else 0.0)
                val = min(1.0 / t, mu_bounds(Mc, cblocks, lower=True).lower)
            if val > best:
                best, arg = float(val), {"t": float(t), "v": [float(x) for x in v]}
    return best, arg
