"""F-16 short-period LPV model fitted to the nonlinear Stevens & Lewis plant.

Pipeline (paper 1, section 3, on the public F-16 data): level-flight trim and
numerical linearisation of :mod:`lpv_design.models.f16` on the paper's grid
``M in {0.35, ..., 0.85} x h in {1000, 5000, 15000, 25000} ft``, extraction of
the short-period coefficients, least-squares fit of each coefficient with
the paper's polynomial form, and the LFT with the paper model's
normalisation and I/O (:mod:`lpv_design.problems.f16_pitch`): states
``(alpha [rad], q [rad/s])``, input ``elevator [rad]``, outputs
``(q, alpha)``, blocks ``mach`` (center 0.6, half range 0.2) and
``altitude`` (m; center 4572, half range 3048).

Polynomial forms (docs/method.md section 4), in ``(delta_M, delta_h)`` - the same span
as the paper's physical monomials: ``Z_alpha, M_q, Z_de`` use
``{1, h, M, M h}``; ``M_alpha, M_de`` add ``{M^2, M^2 h}``.

One deviation from the paper's structure, on purpose: the ``alpha_dot``
coefficient of ``q`` is fitted too (``Z_q``, same form as ``Z_alpha``)
instead of being fixed to 1. The nonlinear model gives ``Z_q`` between
0.90 and 0.96 on the grid (the ``CZq`` damping and ``cos``/``sin`` terms), and
forcing 1 would move the short-period eigenvalues by several percent.

Caveat measured on the data (see ``docs/f16_nonlinear.md``): the book's
tables are piecewise linear in alpha with breakpoints every 5 deg, so the
local derivatives (above all ``M_alpha``) jump where the trim angle of attack
crosses 0, 5 or 10 deg. A polynomial in (M, h) cannot follow those jumps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lpv_design.errors import LPVError
from lpv_design.lft import LFTSystem
from lpv_design.modeling.polynomial import evaluate_polynomial, lft_from_polynomial, naive_order
from lpv_design.models.f16_trim import short_period_at
from lpv_design.problems import f16_pitch as P
from lpv_design.problems.f16_breakpoints import breakpoint_crossings, crossings_markdown
from lpv_design.units import FT
GRID_MACH = (0.35, 0.45, 0.55, 0.65, 0.75, 0.85)
GRID_ALT_FT = (1000.0, 5000.0, 15000.0, 25000.0)
COEFFICIENTS = ("Z_alpha", "M_alpha", "M_q", "Z_de", "M_de", "Z_q")
_P4 = ((0, 0), (0, 1), (1, 0), (1, 1))
_P6 = _P4 + ((2, 0), (2, 1))
#: the paper's monomials per coefficient, exponents of (delta_M, delta_h)
PAPER_FORMS = {"Z_alpha": _P4, "M_alpha": _P6, "M_q": _P4, "Z_de": _P4, "M_de": _P6, "Z_q": _P4}
#: entry of the short-period system matrix [[A, B], [C, D]] (4 x 3) holding each coefficient
POSITION = {"Z_alpha": (0, 0), "Z_q": (0, 1), "M_alpha": (1, 0), "M_q": (1, 1),
            "Z_de": (0, 2), "M_de": (1, 2)}


@dataclass(frozen=True)
class GridPoint:
    """Trim and short-period coefficients at one (Mach, altitude).

    Attributes
    ----------
    mach : 1 ; altitude_ft : ft ; altitude_m : m
    alpha_rad, throttle, elevator_rad : trim values (SI)
    coefficients : dict name -> float (see :class:`lpv_design.models.f16_trim.ShortPeriod`)
    eigenvalues : ndarray (2,) complex, of the direct (alpha, q) block, 1/s
    """

    mach: float
    altitude_ft: float
    altitude_m: float
    alpha_rad: float
    throttle: float
    elevator_rad: float
    coefficients: dict
    eigenvalues: np.ndarray


def linearise_point(mach, altitude_ft, xcg=0.30):
    """Trim + linearise the nonlinear F-16 at one point; returns :class:`GridPoint`."""
    tp, sp = short_period_at(float(mach), float(altitude_ft) * FT, xcg=xcg)
    return GridPoint(float(mach), float(altitude_ft), float(altitude_ft) * FT, tp.alpha_rad,
                     tp.throttle, tp.elevator_rad, sp.as_dict(), sp.eigenvalues())


def linearise_grid(machs=GRID_MACH, altitudes_ft=GRID_ALT_FT, xcg=0.30):
    """:func:`linearise_point` over the tensor grid (Mach outer, altitude inner)."""
    return [linearise_point(m, h, xcg) for m in machs for h in altitudes_ft]


def normalised(mach, altitude_ft):
    """``(delta_M, delta_h)`` of the paper's normalisation (arrays broadcast)."""
    return ((np.asarray(mach, float) - P.MACH_CENTER) / P.MACH_HALF_RANGE,
            (np.asarray(altitude_ft, float) - P.ALT_CENTER_FT) / P.ALT_HALF_RANGE_FT)


@dataclass(frozen=True, eq=False)
class CoefficientFit:
    """Least-squares fit of one coefficient: ``sum_k c_k dM^a_k dh^b_k``.

    Attributes
    ----------
    name : str ; monomials : tuple of (a, b) ; coefficients : ndarray
    rms, max_abs : residual over the grid (coefficient units)
    spread : max - min of the data over the grid
    """

    name: str
    monomials: tuple
    coefficients: np.ndarray
    rms: float
    max_abs: float
    spread: float

    def __call__(self, mach, altitude_ft):
        dm, dh = normalised(mach, altitude_ft)
        return sum(c * dm ** a * dh ** b for (a, b), c in zip(self.monomials, self.coefficients))


def tensor_forms(max_mach_degree, max_altitude_degree):
    """Forms using every monomial ``dM^a dh^b``, ``a <= max_mach_degree``, ``b <= max_altitude_degree``.

    The paper grid (6 Machs x 4 altitudes) determines at most degree 5 x 3 (which interpolates it).
    """
    a_max, b_max = int(max_mach_degree), int(max_altitude_degree)
    if not (0 <= a_max < len(GRID_MACH) and 0 <= b_max < len(GRID_ALT_FT)):
        raise LPVError(f"degrees must satisfy 0 <= Mach degree <= {len(GRID_MACH) - 1} and "
                       f"0 <= altitude degree <= {len(GRID_ALT_FT) - 1} on the paper grid, "
                       f"got {max_mach_degree!r}, {max_altitude_degree!r}")
    mons = tuple((a, b) for a in range(a_max + 1) for b in range(b_max + 1))
    return {name: mons for name in COEFFICIENTS}


def fit_coefficients(points, forms=None):
    """Fit every short-period coefficient over the grid.

    Parameters
    ----------
    points : sequence of GridPoint
    forms : dict name -> sequence of (a, b) exponents of (delta_M, delta_h), optional
        Default :data:`PAPER_FORMS`; pass e.g. all ``a <= 3, b <= 2`` for other orders.

    Returns
    -------
    dict name -> CoefficientFit
    """
    forms = PAPER_FORMS if forms is None else forms
    dm, dh = normalised([p.mach for p in points], [p.altitude_ft for p in points])
    out = {}
    for name in COEFFICIENTS:
        mons = tuple(tuple(int(v) for v in e) for e in forms[name])
        if (0, 0) not in mons:
            raise ValueError(f"forms[{name!r}] must contain the constant monomial (0, 0), got {mons}")
        phi = np.stack([dm ** a * dh ** b for a, b in mons], axis=1)
        if np.linalg.matrix_rank(phi) < len(mons):
            raise ValueError(f"the grid of {len(points)} points does not determine the monomials "
                             f"{mons} of {name}")
        y = np.array([p.coefficients[name] for p in points])
        c = np.linalg.lstsq(phi, y, rcond=None)[0]
        r = phi @ c - y
        out[name] = CoefficientFit(name, mons, c, float(np.sqrt(np.mean(r ** 2))),
                                   float(np.abs(r).max()), float(np.ptp(y)))
    return out


def system_polynomial(fits):
    """Coefficients ``{(a, b): 4x3 array}`` of ``[[A, B], [C, D]]`` in ``(delta_M, delta_h)``."""
    template = P.short_period_template()
    shape = template.system_matrix().shape
    out = {(0, 0): template.system_matrix().copy()}
    out[(0, 0)][POSITION["Z_q"]] = 0.0          # the template's fixed 1 is replaced by the Z_q fit
    for name, fit in fits.items():
        for e, c in zip(fit.monomials, fit.coefficients):
            out.setdefault(e, np.zeros(shape))[POSITION[name]] += c
    return out


def fitted_lft(fits) -> LFTSystem:
    """Reduced short-period LFT (blocks ``mach``, ``altitude`` [m]) of the fitted polynomials."""
    return lft_from_polynomial(system_polynomial(fits), P.scheduling_blocks(),
                               P.short_period_template())


def eigenvalue_error(lft, point):
    """Short-period eigenvalue error of the LFT at a :class:`GridPoint`.

    Returns ``max_i |lambda_fit,i - lambda_dir,i| / max_j |lambda_dir,j|`` with
    eigenvalues paired after sorting (for a complex pair this is the relative
    error ``|d lambda| / |lambda|``; normalising by the spectral radius keeps a
    real pole near zero from dominating).
    """
    ss = lft.evaluate({"mach": point.mach, "altitude": point.altitude_m})
    ef = np.sort_complex(np.linalg.eigvals(np.asarray(ss.A)))
    ed = np.sort_complex(np.asarray(point.eigenvalues))
    return float(np.max(np.abs(ef - ed)) / np.max(np.abs(ed)))


def offgrid_points(n=7, xcg=0.30):
    """``n x n`` Mach/altitude points over the design envelope (M 0.4-0.8, h 5000-25000 ft)."""
    return linearise_grid(np.linspace(0.4, 0.8, n), np.linspace(5000.0, 25000.0, n), xcg)


def in_envelope(point):
    """True when the point lies in the design envelope M 0.4-0.8, h 5000-25000 ft."""
    return 0.4 - 1e-9 <= point.mach <= 0.8 + 1e-9 and 5000 - 1e-6 <= point.altitude_ft <= 25000 + 1e-6


@dataclass(frozen=True, eq=False)
class NonlinearF16Model:
    """Result of :func:`build`.

    Attributes
    ----------
    lft : LFTSystem ; fits : dict name -> CoefficientFit
    grid : list of GridPoint ; offgrid : list of GridPoint
    grid_errors, offgrid_errors : ndarray of :func:`eigenvalue_error`
    xcg : float
    """

    lft: LFTSystem
    fits: dict
    grid: list
    offgrid: list
    grid_errors: np.ndarray
    offgrid_errors: np.ndarray
    xcg: float


def build(xcg=0.30, forms=None, n_offgrid=7):
    """Trim/linearise the grid, fit, build the LFT and measure its eigenvalue errors."""
    grid = linearise_grid(xcg=xcg)
    fits = fit_coefficients(grid, forms)
    lft = fitted_lft(fits)
    off = offgrid_points(n_offgrid, xcg) if n_offgrid else []
    return NonlinearF16Model(lft, fits, grid, off,
                             np.array([eigenvalue_error(lft, p) for p in grid]),
                             np.array([eigenvalue_error(lft, p) for p in off]), xcg)


def lft_vs_polynomial_error(model, n=9):
    """Largest |LFT(A, B) - direct polynomial evaluation| on an n x n grid (LFT realisation check)."""
    worst = 0.0
    poly = system_polynomial(model.fits)
    for m in np.linspace(0.35, 0.85, n):
        for h in np.linspace(1000.0, 25000.0, n):
            ss = model.lft.evaluate({"mach": m, "altitude": h * FT})
            ref = evaluate_polynomial(poly, np.array(normalised(m, h), dtype=float))
            worst = max(worst, float(np.abs(np.asarray(ss.A) - ref[:2, :2]).max()),
                        float(np.abs(np.asarray(ss.B) - ref[:2, 2:]).max()))
    return worst


def _degree_lower_bound(fits):
    """Sum over parameters of the highest power used: a block of a parameter whose entries
    reach degree d needs at least d repetitions (weak but valid lower bound on the order)."""
    mons = [e for f in fits.values() for e, c in zip(f.monomials, f.coefficients) if c != 0.0]
    return int(max(e[0] for e in mons) + max(e[1] for e in mons))


def _where(point):
    """``{"mach", "altitude_m"}`` of a grid point (result vocabulary: SI, unit in the key)."""
    return {"mach": float(point.mach), "altitude_m": float(point.altitude_ft) * FT}


def report(model):
    """Summary numbers (JSON-serialisable)."""
    g_env = np.array([e for p, e in zip(model.grid, model.grid_errors) if in_envelope(p)])
    worst = int(np.argmax(model.grid_errors))
    worst_off = int(np.argmax(model.offgrid_errors)) if len(model.offgrid) else None
    out = {
        "xcg": model.xcg,
        "grid_points": len(model.grid),
        "fit_rms": {k: f.rms for k, f in model.fits.items()},
        "fit_max_abs": {k: f.max_abs for k, f in model.fits.items()},
        "fit_spread": {k: f.spread for k, f in model.fits.items()},
        "eig_max_rel_error_grid": float(model.grid_errors.max()),
        "eig_max_rel_error_grid_at": _where(model.grid[worst]),
        "eig_max_rel_error_grid_in_envelope": float(g_env.max()) if g_env.size else None,
        "eig_max_rel_error_offgrid": (float(model.offgrid_errors.max())
                                      if len(model.offgrid) else None),
        "eig_max_rel_error_offgrid_at": (_where(model.offgrid[worst_off])
                                         if worst_off is not None else None),
        "eig_median_rel_error_offgrid": (float(np.median(model.offgrid_errors))
                                         if len(model.offgrid) else None),
        "offgrid_points": len(model.offgrid),
        "offgrid_fraction_within_2pct": (float(np.mean(model.offgrid_errors <= 0.02))
                                         if len(model.offgrid) else None),
        "max_eval_error": lft_vs_polynomial_error(model),
        "lower_bound_order": _degree_lower_bound(model.fits),
        "naive_order": naive_order(system_polynomial(model.fits)),
    }
    return out


def trim_table(points):
    """Trim schedule over the grid in the lpv-lft/1 ``trim`` layout (SI: Mach, altitude m)."""
    machs = sorted({p.mach for p in points})
    alts = sorted({p.altitude_m for p in points})
    idx = {(p.mach, p.altitude_m): p for p in points}
    vals = {k: [[getattr(idx[(m, h)], k) for h in alts] for m in machs]
            for k in ("alpha_rad", "throttle", "elevator_rad")}
    return {"parameters": ["mach", "altitude"], "grid": [machs, alts], "values": vals}


def build_model(args):
    """Builder for ``lpv-design model f16-nonlinear`` (:data:`lpv_design.commands.model.BUILDERS`).

    Parameters
    ----------
    args : argparse.Namespace
        Uses ``args.xcg`` (default 0.30) and ``args.degrees`` (``(A, B)`` for
        :func:`tensor_forms`, default None = :data:`PAPER_FORMS`).

    Returns
    -------
    (LFTSystem, extra, meta)
    """
    xcg = float(getattr(args, "xcg", 0.30))
    degrees = getattr(args, "degrees", None)
    forms = None if degrees is None else tensor_forms(*degrees)
    model = build(xcg, forms)
    extra = report(model)
    worst = max(breakpoint_crossings(xcg=xcg), key=lambda c: c.bound, default=None)
    extra["eig_error_lower_bound_continuous"] = worst.bound if worst else 0.0
    extra["eig_error_lower_bound_at"] = ({**_where(worst), "variable": worst.variable,
                                          "breakpoint_deg": worst.breakpoint_deg}
                                         if worst else None)
    meta = {"source": "Stevens & Lewis F-16 (lpv_design/models/data/f16_stevens_lewis.json): level trim + "
                      "central-difference linearisation on the paper grid, "
                      + ("paper polynomial forms" if degrees is None else
                         f"all monomials dM^a dh^b with a <= {degrees[0]}, b <= {degrees[1]}")
                      + " (Z_q fitted instead of fixed to 1)",
            "xcg": xcg,
            "grid_mach": list(GRID_MACH), "grid_altitude_ft": list(GRID_ALT_FT),
            "forms": {k: [list(e) for e in f.monomials] for k, f in model.fits.items()},
            "fit_rms": extra["fit_rms"],
            "trim": trim_table(model.grid)}
    return model.lft, extra, meta


# --------------------------------------------------------------------------
# generated documentation table
# --------------------------------------------------------------------------
def _paper_eigs(mach, altitude_ft):
    c = P.paper_coefficients(mach, altitude_ft)
    A, _, _, _ = P.short_period_matrices(c)
    return np.sort_complex(np.linalg.eigvals(A))


def _fmt_eig(ev):
    ev = np.sort_complex(np.asarray(ev))
    if abs(ev[0].imag) > 1e-12:
        return f"{ev[1].real:.3f} ± {abs(ev[1].imag):.3f}j"
    return f"{ev[0].real:.3f}, {ev[1].real:.3f}"


def coefficient_table_markdown(model):
    """Markdown of the paper's coefficients next to ours at the grid points (generated).

    Parameters
    ----------
    model : NonlinearF16Model (from :func:`build`)

    Returns
    -------
    str
    """
    rep = report(model)
    alts = sorted({p.altitude_ft for p in model.grid})
    machs = sorted({p.mach for p in model.grid})
    at = {(p.mach, p.altitude_ft): p for p in model.grid}
    units = {"Z_alpha": "1/s", "M_alpha": "1/s²", "M_q": "1/s", "Z_de": "1/s", "M_de": "1/s²"}
    lines = [
        "# F-16 short-period coefficients: paper (VISTA fits) vs Stevens & Lewis nonlinear model",
        "",
        "Generated by `python -m lpv_design.problems.f16_nonlinear --table docs/f16_coefficients.md`"
        f" (xcg = {model.xcg}); do not edit by hand.",
        "",
        "Each cell: **paper polynomial** / **ours, direct linearisation** / ours, fitted "
        "polynomial (paper form). Definitions as docs/method.md §4: alpha [rad], q [rad/s], "
        "elevator [rad] positive trailing edge down. Rows: Mach; columns: altitude [ft].",
        "",
    ]
    hdr = "| M | " + " | ".join(f"{h:.0f} ft" for h in alts) + " |"
    sep = "|---|" + "---|" * len(alts)
    for name in ("Z_alpha", "M_alpha", "M_q", "Z_de", "M_de"):
        fit = model.fits[name]
        lines += [f"## {name} [{units[name]}]  (fit RMS {fit.rms:.3g}, max {fit.max_abs:.3g}, "
                  f"spread {fit.spread:.3g})", "", hdr, sep]
        for m in machs:
            cells = []
            for h in alts:
                paper = P.paper_coefficients(m, h)[name]
                ours = at[(m, h)].coefficients[name]
                cells.append(f"{paper:.3f} / {ours:.3f} / {fit(m, h):.3f}")
            lines.append(f"| {m:.2f} | " + " | ".join(cells) + " |")
        lines.append("")
    fit = model.fits["Z_q"]
    lines += ["## Z_q (coefficient of q in alpha_dot; the paper fixes 1)  "
              f"(fit RMS {fit.rms:.3g})", "", hdr, sep]
    for m in machs:
        lines.append(f"| {m:.2f} | " + " | ".join(
            f"1 / {at[(m, h)].coefficients['Z_q']:.4f}" for h in alts) + " |")
    lines += ["", "## Trim angle of attack [deg] and short-period eigenvalues [1/s]", "",
              "Cell: trim alpha; paper eigenvalues; ours (direct); ours (fitted LFT); "
              "eigenvalue error of the fit (relative to |lambda|).", "", hdr, sep]
    for m in machs:
        cells = []
        for h in alts:
            p = at[(m, h)]
            ss = model.lft.evaluate({"mach": m, "altitude": h * FT})
            cells.append(f"{np.degrees(p.alpha_rad):.2f}°; {_fmt_eig(_paper_eigs(m, h))}; "
                         f"{_fmt_eig(p.eigenvalues)}; {_fmt_eig(np.linalg.eigvals(ss.A))}; "
                         f"{100 * eigenvalue_error(model.lft, p):.1f} %")
        lines.append(f"| {m:.2f} | " + " | ".join(cells) + " |")
    lines += ["", "## Fit summary", "",
              f"* grid points {rep['grid_points']}, off-grid check points {rep['offgrid_points']} "
              "(7 x 7 over M 0.4-0.8, h 5000-25000 ft)",
              f"* max eigenvalue error: grid {100 * rep['eig_max_rel_error_grid']:.1f} % at "
              f"M {rep['eig_max_rel_error_grid_at']['mach']}, "
              f"{rep['eig_max_rel_error_grid_at']['altitude_m'] / FT:.0f} ft;"
              f" grid inside the design envelope {100 * rep['eig_max_rel_error_grid_in_envelope']:.1f} %;"
              f" off-grid {100 * rep['eig_max_rel_error_offgrid']:.1f} % at "
              f"M {rep['eig_max_rel_error_offgrid_at']['mach']:.3f}, "
              f"{rep['eig_max_rel_error_offgrid_at']['altitude_m'] / FT:.0f} ft; off-grid median "
              f"{100 * rep['eig_median_rel_error_offgrid']:.1f} %; off-grid within 2 %: "
              f"{100 * rep['offgrid_fraction_within_2pct']:.0f} %",
              f"* LFT order {model.lft.order} "
              f"({', '.join(f'{b.name} x{b.size}' for b in model.lft.blocks)}); "
              f"LFT vs polynomial max |error| {rep['max_eval_error']:.1e}",
              ""]
    lines += _breakpoint_section(model.xcg) + _order_section(model)
    return "\n".join(lines)


def _breakpoint_section(xcg):
    return ["## Where the direct eigenvalues jump (trim crosses a table breakpoint)", "",
            "Constant-Mach lines M 0.40, 0.45, ..., 0.80 scanned over 5000-25000 ft; eigenvalues "
            "2 ft below/above each crossing. The last column is a lower bound on the worst "
            "eigenvalue error of every model whose eigenvalues are continuous in (M, h), "
            "i.e. every LFT (`lpv_design.problems.f16_breakpoints`).", "",
            crossings_markdown(breakpoint_crossings(xcg=xcg)), ""]


#: (Mach degree, altitude degree) of the tensor forms compared in the generated table
ORDER_STUDY = ((2, 1), (2, 2), (3, 2), (3, 3), (4, 2), (4, 3), (5, 3))


def _order_section(model):
    lines = ["## Eigenvalue error against fit order", "",
             "`lpv-design model f16-nonlinear --degrees A,B` (all monomials dM^a dh^b, a <= A, "
             "b <= B); off-grid = the same 7 x 7 envelope grid.", "",
             "| forms | LFT order | grid max | grid max in envelope | off-grid median | "
             "off-grid max | off-grid within 2 % |", "|---|---|---|---|---|---|---|"]
    cases = [("paper", None)] + [(f"{a},{b}", tensor_forms(a, b)) for a, b in ORDER_STUDY]
    for label, forms in cases:
        lft = fitted_lft(fit_coefficients(model.grid, forms))
        ge = np.array([eigenvalue_error(lft, p) for p in model.grid])
        ie = np.array([e for p, e in zip(model.grid, ge) if in_envelope(p)])
        oe = np.array([eigenvalue_error(lft, p) for p in model.offgrid])
        lines.append(f"| {label} | {lft.order} | {100 * ge.max():.1f} % | {100 * ie.max():.1f} % | "
                     f"{100 * np.median(oe):.1f} % | {100 * oe.max():.1f} % | "
                     f"{100 * np.mean(oe <= 0.02):.0f} % |")
    return lines + [""]


def _main(argv=None):
    import argparse

    ap = argparse.ArgumentParser(description="Generate docs/f16_coefficients.md")
    ap.add_argument("--table", required=True, help="output markdown file")
    ap.add_argument("--xcg", type=float, default=0.30)
    args = ap.parse_args(argv)
    text = coefficient_table_markdown(build(args.xcg))
    with open(args.table, "w", encoding="utf-8") as fh:
        fh.write(text)
    print(f"wrote {args.table}")


if __name__ == "__main__":
    _main()
