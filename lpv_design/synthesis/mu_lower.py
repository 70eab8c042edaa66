"""μ lower bounds: power iteration and real-eigenvalue scans that build a destabilising Δ.

The perturbation that makes ``I - M Δ`` singular is returned with the bound, so it can be
checked; the method is in :mod:`lpv_design.synthesis.mu`.
"""

from __future__ import annotations

import numpy as np

from lpv_design.synthesis.mu_structures import TINY, structure_of


# --------------------------------------------------------------------------- lower bound
def _align(a, w, st, real_sign: bool):
    """Structured Delta (padded, n x n) aligning a (M-output side) with w (M-input side)."""
    n = st.n
    Delta = np.zeros((n, n), dtype=complex)
    for code, sl, i0, i1 in st.info:
        ai, wi = a[sl], w[sl]
        if code == 0:  # complex full
            na2, nw2 = np.vdot(ai, ai).real, np.vdot(wi, wi).real
            if na2 > TINY and nw2 > TINY:
                Delta[sl, sl] = np.outer(wi, ai.conj()) / np.sqrt(na2 * nw2)
        else:
            s = np.vdot(ai, wi)  # a^H w
            if code == 1 and real_sign:
                q = 1.0 if s.real >= 0 else -1.0
            else:
                q = s / abs(s) if abs(s) > TINY else 1.0
            idx = np.arange(i0, i1)
            Delta[idx, idx] = q
    return Delta


def _power(Mp, st, a, w, real_sign, maxit, target):
    best, bestD = 0.0, None
    prev = -1.0
    for it in range(maxit):
        Delta = _align(a, w, st, real_sign)
        if not real_sign:
            ev = np.linalg.eigvals(Mp @ Delta)
            aev = np.abs(ev)
            j = int(np.argmax(aev))
            r = float(aev[j])
            if r > best:
                best, bestD = r, Delta * (np.conj(ev[j]) / r)
            if best >= target * (1 - 1e-9):
                break
        b = Delta @ a
        z = Delta.conj().T @ w
        a_new = Mp @ b
        w_new = Mp.conj().T @ z
        na, nw = np.sqrt(np.vdot(a_new, a_new).real), np.sqrt(np.vdot(w_new, w_new).real)
        if na <= TINY or nw <= TINY:
            break
        a, w = a_new / na, w_new / nw
        if abs(na - prev) <= 1e-10 * na:
            if real_sign:
                bestD = _align(a, w, st, real_sign)
            break
        prev = na
    if real_sign and bestD is None:
        bestD = _align(a, w, st, real_sign)
    return best, bestD


def _scan_real_crossings(Mp, family, grid, floor):
    """Largest |lambda| over eigenvalues of Mp @ family(t) that cross the real axis for t in grid.

    ``family(t)`` returns a structured Delta with block norms <= 1; a real eigenvalue
    ``lambda`` of ``Mp Delta`` gives ``det(I - Mp Delta / lambda) = 0``, i.e. mu >= |lambda|.
    Crossings are bracketed on the grid and refined by bisection along the tracked branch.
    Returns (value, Delta / lambda) or (floor, None).
    """
    scale = max(float(np.linalg.norm(Mp, 2)), TINY)
    best, bestD = floor, None
    E = np.linalg.eigvals(Mp[None, :, :] @ np.stack([family(t) for t in grid]))
    for k in range(len(grid)):
        for lam in E[k]:  # (nearly) exactly real at a grid point
            if abs(lam.imag) <= 1e-13 * scale and abs(lam.real) > best:
                best, bestD = abs(lam.real) * (1 - 1e-12), family(grid[k]) / lam.real
    for k in range(len(grid) - 1):
        e1 = E[k + 1]
        for lam in E[k]:
            if abs(lam) <= max(best, 1e-12 * scale):
                continue
            j = int(np.argmin(np.abs(e1 - lam)))
            other = e1[j]
            if (lam.imag > 0) == (other.imag > 0):
                continue
            ta, tb, la, lb = grid[k], grid[k + 1], lam, other
            side = 0
            for it in range(60):
                # Illinois regula falsi on Im(lambda) along the tracked branch (bisection every 4th step)
                fa, fb = la.imag, lb.imag
                if it % 4 == 3 or fa == fb:
                    tm = 0.5 * (ta + tb)
                else:
                    wa, wb = (0.5 if side == -1 else 1.0), (0.5 if side == 1 else 1.0)
                    tm = (ta * fb * wa - tb * fa * wb) / (fb * wa - fa * wb)
                    if not (min(ta, tb) < tm < max(ta, tb)):
                        tm = 0.5 * (ta + tb)
                em = np.linalg.eigvals(Mp @ family(tm))
                lm = em[int(np.argmin(np.abs(em - la)))]
                if (lm.imag > 0) == (la.imag > 0):
                    ta, la, side = tm, lm, -1
                else:
                    tb, lb, side = tm, lm, 1
                if min(abs(la.imag), abs(lb.imag)) <= 1e-14 * scale or abs(tb - ta) <= 1e-15:
                    break
            if abs(la.imag) <= abs(lb.imag):
                tr, lr = ta, la
            else:
                tr, lr = tb, lb
            if abs(lr.imag) > 1e-9 * abs(lr) or lr.real == 0:
                continue  # bracket did not close onto a real eigenvalue (branch mix-up)
            val = min(abs(la), abs(lb)) * (1 - 1e-10)
            if val > best:
                best, bestD = val, family(tr) / lr.real
    return best, bestD


def _real_eig_lower(Mp, Delta, st, nphi=48, nreal=24, target=np.inf):
    """Real-block heuristic: real eigenvalues of Mp Delta along 1-D families through Delta.

    Families: (i) the complex blocks rotated by a common phase e^{j phi}; (ii) for each
    real block, its value swept over [-1, 1] with the others fixed. Every Delta keeps
    block norms <= 1, so each real eigenvalue found is a valid lower bound.
    """
    cmask = np.zeros(st.n, dtype=bool)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind != "real_scalar":
            cmask[sl] = True
    best, bestD = 0.0, None
    if cmask.any():
        def fam_phase(phi):
            D = Delta.copy()
            D[cmask, :] *= np.exp(1j * phi)
            return D
        best, bestD = _scan_real_crossings(Mp, fam_phase, np.linspace(0.0, 2 * np.pi, nphi + 1), best)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind != "real_scalar":
            continue
        if best >= target * (1 - 1e-9):
            break

        def fam_real(t, sl=sl):
            D = Delta.copy()
            D[sl, sl] = t * np.eye(sl.stop - sl.start)
            return D
        v, D = _scan_real_crossings(Mp, fam_real, np.linspace(-1.0, 1.0, nreal + 1), best)
        if D is not None:
            best, bestD = v, D
    return best, bestD


def _closure_lower(Mp, st, directions, floor, upper, maxit, ngrid=41):
    """Mixed lower bound by closing the real blocks: delta_R = t v, then a complex lower bound.

    With ``F(t) = M_CC + M_CR D_R (I - M_RR D_R)^-1 M_RC`` (``D_R = t diag(v)``, ``max|v| = 1``) and
    a complex perturbation ``Delta_C`` destabilising ``F`` with ``sigma(Delta_C) = 1/beta(t)``,
    ``blockdiag(D_R, Delta_C)`` destabilises ``M``: ``mu >= min(1/|t|, beta(t))``. ``t`` is scanned
    over ``[-1/floor, 1/floor]`` (beyond it no improvement is possible) and refined locally.
    """
    rmask = np.zeros(st.n, dtype=bool)
    for b, sl in zip(st.blocks, st.slices()):
        if b.kind == "real_scalar":
            rmask[sl] = True
    R, C = np.nonzero(rmask)[0], np.nonzero(~rmask)[0]
    cblocks = tuple(b for b in st.blocks if b.kind != "real_scalar")
    cst = structure_of(cblocks)
    MRR, MRC, MCR, MCC = Mp[np.ix_(R, R)], Mp[np.ix_(R, C)], Mp[np.ix_(C, R)], Mp[np.ix_(C, C)]
    I_R = np.eye(R.size)
    best, bestD = floor, None
    tmax = 1.0 / max(floor, 1e-12 * upper, TINY)

    def value(t, v):
        DR = t * np.diag(v).astype(complex)
        try:
            X = np.linalg.solve(I_R - MRR @ DR, MRC)
        except np.linalg.LinAlgError:
            return 0.0, None
        F = MCC + MCR @ DR @ X
        Us, sv, Vh = np.linalg.svd(F)
        if sv[0] <= TINY:
            return 0.0, None
        r, Dc = _power(F, cst, Us[:, 0], Vh[0].conj(), False, maxit, np.inf)
        if Dc is None or r <= TINY:
            return 0.0, None
        val = min(1.0 / max(abs(t), TINY), r)
        Dfull = np.zeros((st.n, st.n), complex)
        Dfull[np.ix_(R, R)] = DR
        Dfull[np.ix_(C, C)] = Dc / r
        return val, Dfull

    for v in directions:
        v = np.asarray(v, float)
        if not np.any(v):
            continue
        v = v / np.max(np.abs(v))
        ts = np.linspace(-tmax, tmax, ngrid)
        vals = [value(t, v) for t in ts]
        k = int(np.argmax([x[0] for x in vals]))
        if vals[k][0] > best:
            best, bestD = vals[k]
        # golden-section refinement around the best grid point
        a, b = ts[max(k - 1, 0)], ts[min(k + 1, ngrid - 1)]
        gr = 0.5 * (np.sqrt(5.0) - 1.0)
        c, d = b - gr * (b - a), a + gr * (b - a)
        vc, vd = value(c, v), value(d, v)
        for _ in range(40):
            if vc[0] >= vd[0]:
                b, d, vd = d, c, vc
                c = b - gr * (b - a)
                vc = value(c, v)
            else:
                a, c, vc = c, d, vd
                d = a + gr * (b - a)
                vd = value(d, v)
            if b - a <= 1e-10 * max(abs(a), abs(b), 1e-12):
                break
        for cand in (vc, vd):
            if cand[0] > best and cand[1] is not None:
                best, bestD = cand
        if best >= upper * (1 - 1e-9):
            break
    if bestD is not None:
        best *= (1 - 1e-12)
    return best, bestD


def lower_bound(Mp, st, P, upper, maxit, dvec=None, svd=None):
    """Valid lower bound and the destabilising padded Delta (scaled so I - Mp Delta is singular).

    Starts from the top singular vectors of the D-scaled matrix ``D M D^-1`` (``P = D^2``;
    ``dvec`` gives a diagonal D directly and ``svd`` its SVD when already computed), then
    from those of ``M``.
    """
    n = st.n
    if upper <= 0:
        return 0.0, np.zeros((n, n), complex)
    has_real = bool(np.any(st.itype == 1))
    if dvec is not None:
        if svd is None:
            svd = np.linalg.svd((dvec[:, None] * Mp) / dvec[None, :])
        Us, _, Vh = svd
        first = (Us[:, 0] / dvec, Vh[0].conj() * dvec)
    else:
        ev, U = np.linalg.eigh(0.5 * (P + P.conj().T))
        Dh = (U * np.sqrt(np.maximum(ev, TINY))) @ U.conj().T
        Dhi = (U / np.sqrt(np.maximum(ev, TINY))) @ U.conj().T
        Us, _, Vh = np.linalg.svd(Dh @ Mp @ Dhi)
        first = (Dhi @ Us[:, 0], Dh @ Vh[0].conj())

    def starts():
        yield first
        if n > 1:
            Us2, _, Vh2 = np.linalg.svd(Mp)
            yield Us2[:, 0], Vh2[0].conj()

    best, bestD = 0.0, np.zeros((n, n), complex)
    scanned = []
    for a0, w0 in starts():
        a0 = a0 / max(np.sqrt(np.vdot(a0, a0).real), TINY)
        w0 = w0 / max(np.sqrt(np.vdot(w0, w0).real), TINY)
        if not has_real:
            r, D = _power(Mp, st, a0, w0, False, maxit, upper)
            if r > best and D is not None:
                best, bestD = r, D / r
        else:
            for real_sign in (False, True):
                _, D = _power(Mp, st, a0, w0, real_sign, maxit, upper)
                if D is None:
                    continue
                # project real blocks of a complex-iteration Delta to +/-1
                for b, sl in zip(st.blocks, st.slices()):
                    if b.kind == "real_scalar":
                        q = D[sl.start, sl.start]
                        D[sl, sl] = (1.0 if q.real >= 0 else -1.0) * np.eye(sl.stop - sl.start)
                # the scans are invariant to a common phase of the complex blocks: skip repeats
                if any(np.allclose(D, E, atol=1e-9) for E in scanned):
                    continue
                scanned.append(D)
                r, Dr = _real_eig_lower(Mp, D, st, target=upper)
                if r > best:
                    best, bestD = r, Dr
        if best >= upper * (1 - 1e-9):
            break
    if has_real and not np.all(st.itype == 1) and best < upper * (1 - 1e-6):
        # real-block heuristic 2: close the real blocks along directions (each real block alone,
        # then the sign patterns of the scanned candidates) and bound the complex remainder
        nreal = int(np.sum(st.itype == 1))
        dirs = list(np.eye(nreal))
        ridx = [sl.start for b, sl in zip(st.blocks, st.slices()) if b.kind == "real_scalar"]
        for D in scanned:
            dirs.append(np.real(np.diag(D)[ridx]))
        # expand per-block directions to per-channel (repeated scalars)
        sizes = [sl.stop - sl.start for b, sl in zip(st.blocks, st.slices()) if b.kind == "real_scalar"]
        dirs = [np.repeat(v, sizes) for v in dirs]
        r, Dr = _closure_lower(Mp, st, dirs, best, upper, maxit)
        if Dr is not None and r > best:
            best, bestD = r, Dr
    return best, bestD
