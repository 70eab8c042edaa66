"""Explicit structured witnesses ``(Delta, w)`` that reproduce the data: upper bounds on
the structured validation level (local optimisation from the full-block witness)."""

from __future__ import annotations

import math

import numpy as np

from lpv_design.validation.exact_levels import gamma_full_block

__all__ = ["structured_witness"]


def structured_witness(forms, structure, n_starts=1, seed=0, target=None):
    """Explicit structured ``(Delta, w)`` reproducing the data: an upper bound on gamma.

    Minimises ``max(max_k ||Delta_k||, ||w||)`` over the block values
    (real scalars real, complex scalars complex, full blocks via their
    ``(xi, eta)`` pair) by SLSQP from a few starts. Per frequency.

    Returns
    -------
    (ndarray (nf,), tuple of ndarray)
        Witness levels and the witness ``Delta_n`` matrices.
    """
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    nf = forms.Lxi.shape[0]
    nxi = forms.Lxi.shape[1]
    levels = np.full(nf, np.inf)
    deltas = []
    # parametrise the free vector xi directly (x = [xi; 1]); constraints per block
    slices = []
    i0 = j0 = 0
    for b in structure:
        slices.append((b, slice(i0, i0 + b.n_xi), slice(j0, j0 + b.n_eta)))
        i0, j0 = i0 + b.n_xi, j0 + b.n_eta
    full = gamma_full_block(forms)
    scalar_only = all(b.kind != "complex_full" for b in structure)
    for f in range(nf):
        Le, Lw = forms.Leta[f], forms.Lw[f]
        if scalar_only:
            tg = None if target is None else float(target[f])
            lev, x = _scalar_witness(forms, f, slices, _full_witness_xi(forms, f, full), rng,
                                     n_starts, tg)
            levels[f] = math.sqrt(lev) if np.isfinite(lev) else np.inf
            deltas.append(_delta_from_x(forms, f, x, slices) if x is not None else None)
            continue

        def unpack(z):
            xi = z[:nxi] + 1j * z[nxi:2 * nxi]
            return np.concatenate([xi, [1.0]]), z[-1]

        def cons(z):
            x, g = unpack(z)
            eta = Le @ x
            out = [g - np.vdot(Lw @ x, Lw @ x).real]
            for b, sx, se in slices:
                xi_k, eta_k = x[:-1][sx], eta[se]
                out.append(g * np.vdot(eta_k, eta_k).real - np.vdot(xi_k, xi_k).real)
            return np.array(out)

        def eqs(z):
            x, _ = unpack(z)
            eta = Le @ x
            out = []
            for b, sx, se in slices:
                if b.kind == "complex_full" or b.n_xi == 0:
                    continue
                xi_k, eta_k = x[:-1][sx], eta[se]
                # scalar block: xi_k parallel to eta_k (and in phase if real)
                M = np.outer(xi_k, np.conj(eta_k))
                if b.kind == "real_scalar":
                    out.extend(np.imag(np.diag(M)))
                    if b.n_xi > 1:
                        out.extend(np.abs(M - np.diag(np.diag(M))).ravel())
                        d = np.diag(M).real
                        ne = np.abs(eta_k) ** 2
                        out.extend(d[1:] * ne[0] - d[0] * ne[1:])
                else:
                    if b.n_xi > 1:
                        out.extend(np.abs(M - np.diag(np.diag(M))).ravel())
                        ne = np.abs(eta_k) ** 2
                        out.extend(np.abs(np.diag(M)[1:] * ne[0] - np.diag(M)[0] * ne[1:]))
            return np.array(out) if out else np.zeros(0)

        starts = []
        # start from the full-block witness xi and from random points
        xw = _full_witness_xi(forms, f, full)
        starts.append(xw)
        scale = max(np.linalg.norm(xw), 1e-3)
        for _ in range(n_starts):
            starts.append(scale * (rng.standard_normal(nxi) + 1j * rng.standard_normal(nxi)))
        starts.append(np.zeros(nxi, complex))
        best = (np.inf, None)
        for s in starts:
            x = np.concatenate([s, [1.0]])
            g0 = _level_at(forms, f, x, slices)
            z0 = np.concatenate([s.real, s.imag, [g0 * 1.01 + 1e-12]])
            cl = [{"type": "ineq", "fun": cons}]
            if eqs(z0).size:
                cl.append({"type": "eq", "fun": eqs})
            try:
                res = minimize(lambda z: z[-1], z0, method="SLSQP", constraints=cl,
                               options={"maxiter": 200, "ftol": 1e-12})
                zs = res.x
            except (ValueError, np.linalg.LinAlgError):
                zs = z0
            x, _ = unpack(zs)
            x = _project_structure(forms, f, x, slices)
            lev = _level_at(forms, f, x, slices)
            if lev < best[0]:
                best = (lev, x)
        levels[f] = math.sqrt(best[0]) if np.isfinite(best[0]) else np.inf
        deltas.append(_delta_from_x(forms, f, best[1], slices) if best[1] is not None else None)
    return levels, tuple(deltas)


def _scalar_witness(forms, f, slices, xi_full, rng, n_starts, target=None):
    """Witness over the scalar block values directly (Nelder-Mead, multi-start).

    Parameters are ``delta_k`` (real, or real+imag for complex scalars);
    ``xi`` solves the loop ``xi = Delta (M11 xi + b)`` and ``w`` follows from
    the data, so every candidate reproduces the data exactly; the objective
    is ``max(max_k |delta_k|^2, ||w||^2)`` (= gamma^2 of the candidate).
    """
    from scipy.optimize import minimize

    Lx, Le = forms.Lxi[f], forms.Leta[f]
    n = Lx.shape[1] - 1
    npar = [(1 if b.kind == "real_scalar" else 2) for b, _, _ in slices]

    def delta_mat(p):
        d = np.zeros(n, complex)
        i = 0
        for (b, sx, _), k in zip(slices, npar):
            d[sx] = p[i] + (1j * p[i + 1] if k == 2 else 0.0)
            i += k
        return np.diag(d)

    def candidate(p):
        D = delta_mat(p)
        lhs = Lx[:, :-1] - D @ Le[:, :-1]
        rhs = D @ Le[:, -1] - Lx[:, -1]
        try:
            v = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            return None
        return np.concatenate([v, [1.0]])

    def objective(p):
        x = candidate(p)
        if x is None:
            return np.inf
        w = forms.Lw[f] @ x
        return max(float(np.max(np.abs(p))) ** 2 if p.size else 0.0, np.vdot(w, w).real)

    # starts: the full-block witness projected on the structure, zero, random
    x0 = np.concatenate([xi_full, [1.0]])
    x0 = _project_structure(forms, f, x0, slices)
    eta = Le @ x0
    p0 = []
    for (b, sx, se), k in zip(slices, npar):
        ne = np.vdot(eta[se], eta[se]).real
        dk = np.vdot(eta[se], x0[:-1][sx]) / ne if ne > 0 else 0.0
        p0.extend([dk.real] if k == 1 else [dk.real, dk.imag])
    p0 = np.asarray(p0, float)
    scale = max(np.max(np.abs(p0)) if p0.size else 0.0, 0.1)
    starts = [p0, np.zeros_like(p0)] + [scale * rng.standard_normal(p0.size)
                                        for _ in range(n_starts)]
    best_val, best_p = np.inf, None
    goal = np.inf if target is None else (target * (1 + 1e-4)) ** 2
    for p in starts:
        res = minimize(objective, p, method="Nelder-Mead",
                       options={"xatol": 1e-9, "fatol": 1e-13, "maxiter": 1500})
        if res.fun < best_val:
            best_val, best_p = float(res.fun), res.x
        if best_val <= goal:
            return best_val, candidate(best_p)
    # one restart from the best point (Nelder-Mead may stall at the kink of the max)
    res = minimize(objective, best_p, method="Nelder-Mead",
                   options={"xatol": 1e-10, "fatol": 1e-14, "maxiter": 1500})
    if res.fun < best_val:
        best_val, best_p = float(res.fun), res.x
    if best_p is None or not np.isfinite(best_val):
        return np.inf, None
    return best_val, candidate(best_p)


def _full_witness_xi(forms, f, full):
    d = full.witness_delta[f]
    # xi = Delta eta with xi = Lxi x, eta = Leta x, x = [v; 1]
    Lx, Le = forms.Lxi[f], forms.Leta[f]
    lhs = Lx[:, :-1] - d @ Le[:, :-1]
    rhs = d @ Le[:, -1] - Lx[:, -1]
    try:
        return np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    except np.linalg.LinAlgError:
        return np.zeros(lhs.shape[1], complex)


def _project_structure(forms, f, x, slices):
    """Replace each block's xi by the exact structured image of eta (kills SLSQP residuals)."""
    x = x.copy()
    for _ in range(3):
        eta = forms.Leta[f] @ x
        for b, sx, se in slices:
            xi_k, eta_k = x[:-1][sx], eta[se]
            ne2 = np.vdot(eta_k, eta_k).real
            if ne2 <= 0 or b.kind == "complex_full":
                continue
            delta = np.vdot(eta_k, xi_k) / ne2
            if b.kind == "real_scalar":
                delta = delta.real
            x[:-1][sx] = delta * eta_k
    return x


def _level_at(forms, f, x, slices):
    """gamma^2 of the explicit candidate x (structure-consistent after projection)."""
    eta = forms.Leta[f] @ x
    w = forms.Lw[f] @ x
    g = np.vdot(w, w).real
    for b, sx, se in slices:
        xi_k, eta_k = x[:-1][sx], eta[se]
        nx = np.vdot(xi_k, xi_k).real
        ne = np.vdot(eta_k, eta_k).real
        if nx > 1e-300:
            if ne <= 0:
                return np.inf
            if b.kind != "complex_full":
                delta = np.vdot(eta_k, xi_k) / ne
                if b.kind == "real_scalar" and abs(delta.imag) > 1e-9 * max(abs(delta), 1e-300):
                    return np.inf
                if np.linalg.norm(xi_k - delta * eta_k) > 1e-9 * max(np.sqrt(nx), 1e-300):
                    return np.inf
            g = max(g, nx / ne)
    return g


def _delta_from_x(forms, f, x, slices):
    eta = forms.Leta[f] @ x
    n = forms.Lxi.shape[1]
    d = np.zeros((n, forms.Leta.shape[1]), complex)
    for b, sx, se in slices:
        xi_k, eta_k = x[:-1][sx], eta[se]
        ne = np.vdot(eta_k, eta_k).real
        if ne > 0:
            if b.kind == "complex_full":
                d[sx, se] = np.outer(xi_k, np.conj(eta_k)) / ne
            else:
                d[sx, se] = np.vdot(eta_k, xi_k) / ne * np.eye(b.n_xi)
    return d
