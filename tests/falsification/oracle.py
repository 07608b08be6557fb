"""What a certificate is checked against: lower bounds from f alone, and high-precision values.

Three attacks, none of them reading the symbolic Jacobian the certificate encloses:

- :func:`lower_bound`: ``max ‖S J S⁻¹‖₂`` over samples of box × U (uniform, the corners and
  the edge midpoints), J by central differences of ``system.step``, refined by local
  optimisation (L-BFGS-B, then Nelder-Mead) from the best few. The best points are then
  *verified*: J again at 60 digits by :class:`~tests.falsification.evaluator.Model` (only
  where f is one smooth branch around the point), so a reported lower bound is the norm of
  the true Jacobian at a point of the box, not a finite-difference artefact (a central
  difference across a kink mixes the two sides' columns).
- :func:`secant_bound`: ``‖S (f(x) - f(y))‖ / ‖S (x - y)‖`` over pairs of the box (far
  apart, and close: a jump of f makes close pairs' ratios unbounded), verified at 60 digits.
  A certified L bounds it wherever f is continuous on the box, and the certificate promises
  to refuse a box where f may jump.
- :func:`check_enclosures`: the interval enclosures of the tapes of ``f`` and ``∂f/∂x`` on
  random sub-boxes (wide, narrow, a point) must hold the 60-digit values at points inside;
  so must one of the piecewise enclosures (``enclose_pieces``, where the code has it).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import minimize

from pipeline.certify import intervals
from pipeline.systems import DeclaredSystem
from tests.falsification.evaluator import Model, mpf, to_float

__all__ = ["EnclosureReport", "LowerBound", "OracleSettings", "Secant", "check_enclosures",
           "contraction_norms", "finite_difference_jacobians", "lower_bound", "secant_bound",
           "steps"]


@dataclass(frozen=True)
class OracleSettings:
    """How hard the oracle tries.

    Attributes
    ----------
    samples : int
        Uniform samples of box × U (besides corners, edge midpoints and the centre).
    starts : int
        Local optimisations, from the best samples.
    local_iterations : int
        Iterations of each L-BFGS-B run.
    verify : int
        Candidate maxima verified at 60 digits.
    secant_pairs : int
    enclosure_boxes : int
        Random sub-boxes besides the whole box and a point.
    points_per_box : int
    enclosure_rel : float
        An enclosure may miss a 60-digit value by at most ``enclosure_rel·(1 + |v|)`` (the
        tapes' constants are doubles that CasADi folded, and derivative formulas round theirs):
        misses below it are counted as ulp-level, above it as violations.
    """

    samples: int = 1024
    starts: int = 4
    local_iterations: int = 30
    verify: int = 4
    secant_pairs: int = 512
    enclosure_boxes: int = 3
    points_per_box: int = 2
    enclosure_rel: float = 1e-12


#: the 60-digit Jacobian's own error (a central difference at step 1e-25): no miss below it
_NOISE = 1e-30


# --- the norms ------------------------------------------------------------------------------

def _factor(S: np.ndarray | None, k: int) -> tuple[np.ndarray, np.ndarray]:
    if S is None:
        return np.eye(k), np.eye(k)
    S = np.asarray(S, dtype=float)
    return S, np.linalg.inv(S)


def contraction_norms(J: np.ndarray, S: np.ndarray | None, rows: np.ndarray) -> np.ndarray:
    """``‖S J[rows, rows] S⁻¹‖₂`` for a batch of Jacobians (−inf where J is not finite).

    Parameters
    ----------
    J : (N, n, n) array
    S : (k, k) array or None
    rows : (k,) int array

    Returns
    -------
    (N,) array
    """
    block = J[:, rows][:, :, rows]
    finite = np.isfinite(block).all(axis=(1, 2))
    block = np.where(finite[:, None, None], block, 0.0)
    S, S_inv = _factor(S, rows.size)
    values = np.linalg.norm(S @ block @ S_inv, ord=2, axis=(1, 2))
    return np.where(finite, values, -np.inf)


def steps(low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Central-difference steps per state: small against the box, large against rounding.

    ``1e-5`` of the width (truncation error ~1e-10 relative on a smooth f), at least ``1e-9``
    of the coordinate's magnitude (rounding error ``ε |f| / h``), at most a quarter of the
    width, so the stencil of a point moved inward stays in the box.

    Parameters
    ----------
    low, high : (n,) arrays

    Returns
    -------
    (n,) array
    """
    width = high - low
    h = np.maximum(1e-5 * width, 1e-9 * (1.0 + np.abs(low) + np.abs(high)))
    return np.where(width > 0, np.minimum(h, width / 4), h)


def _inward(x: np.ndarray, low: np.ndarray, high: np.ndarray, h: np.ndarray) -> np.ndarray:
    """States moved at least h inside the box: the stencil never leaves it (a switch just
    outside the box must not be differenced across)."""
    inner = high - low > 2 * h
    return np.where(inner, np.clip(x, low + h, high - h), x)


def finite_difference_jacobians(system: DeclaredSystem, z: np.ndarray, h: np.ndarray
                                ) -> np.ndarray:
    """``∂f/∂x`` by central differences of ``system.step`` at points ``z = (x, u)``.

    Parameters
    ----------
    system : DeclaredSystem
    z : (N, n + p) array
    h : (n,) array
        The step per state.

    Returns
    -------
    (N, n, n) array (NaN or ±inf where f is not finite on the stencil)
    """
    n = system.n
    count = z.shape[0]
    x, u = z[:, :n], z[:, n:]
    offsets = np.concatenate([np.diag(h), -np.diag(h)])
    states = (x[:, None, :] + offsets[None]).reshape(-1, n)
    inputs = np.repeat(u, 2 * n, axis=0)
    with np.errstate(all="ignore"):
        values = np.asarray(system.step(states, inputs)).reshape(count, 2 * n, n)
        columns = (values[:, :n, :] - values[:, n:, :]) / (2 * h)[None, :, None]
    return columns.transpose(0, 2, 1)


# --- the lower bound ------------------------------------------------------------------------

@dataclass
class LowerBound:
    """The oracle's lower bound on ``sup ‖S J S⁻¹‖₂``.

    Attributes
    ----------
    value : float
        The largest verified value (−inf if none verified).
    point : list of float or None
        Where (``(x, u)``).
    fd_value : float
        The largest central-difference value found (unverified).
    fd_point : list of float or None
    fd_point_value : float or None
        The verified value at ``fd_point`` (None: it could not be verified there).
    undefined : int
        Samples where f is not finite (a certificate there bounds nothing).
    undefined_point : list of float or None
        One of them.
    mismatches : list of dict
        Points where the 60-digit f and ``system.step`` disagree (an evaluator defect: the
        point is then not used).
    """

    value: float = -np.inf
    point: list[float] | None = None
    fd_value: float = -np.inf
    fd_point: list[float] | None = None
    fd_point_value: float | None = None
    undefined: int = 0
    undefined_point: list[float] | None = None
    mismatches: list[dict[str, Any]] = field(default_factory=list)


def _samples(low: np.ndarray, high: np.ndarray, count: int, rng: np.random.Generator
             ) -> np.ndarray:
    """Uniform points, the corners, the edge midpoints and the centre of a box."""
    d = low.size
    points = [rng.uniform(low, high, (count, d)), ((low + high) / 2)[None]]
    if d <= 7:
        corners = np.array(np.meshgrid(*[[0.0, 1.0]] * d, indexing="ij")).reshape(d, -1).T
        points.append(low + corners * (high - low))
        for i in range(d):  # edge midpoints: one coordinate at its middle, the rest at ends
            edge = corners[corners[:, i] == 0].copy()
            edge[:, i] = 0.5
            points.append(low + edge * (high - low))
    return np.concatenate(points)


def mismatch(system: DeclaredSystem, model: Model, x: np.ndarray, u: np.ndarray
             ) -> dict[str, Any] | None:
    """Where the high-precision f and ``system.step`` disagree beyond rounding, both values.

    A disagreement is an evaluator defect, or an f that doubles cannot resolve (the cosine of
    ``1e23``): either way the point is not used for a verified bound.

    Parameters
    ----------
    system : DeclaredSystem
    model : Model
    x, u : arrays

    Returns
    -------
    dict or None
    """
    precise = model.value(x, u)
    with np.errstate(all="ignore"):
        double = np.asarray(system.step(x[None], u[None]))[0]
    if precise is None or not np.all(np.isfinite(double)):
        return None
    if np.all(np.abs(precise - double) <= 1e-9 * (1 + np.abs(precise))):
        return None
    return {"x": x.tolist(), "u": u.tolist(), "evaluator": precise.tolist(),
            "step": double.tolist()}


def _verified(system: DeclaredSystem, model: Model, z: np.ndarray, low: np.ndarray,
              high: np.ndarray, S: np.ndarray | None, rows: np.ndarray,
              rng: np.random.Generator, report: LowerBound) -> tuple[float, np.ndarray] | None:
    """The 60-digit norm at z, or at a point 1e-9 of the box away where z sits on a switch."""
    n = system.n
    for attempt in range(4):
        point = z.copy()
        if attempt:
            point = np.clip(z + 1e-9 * (high - low) * rng.uniform(-1, 1, z.size), low, high)
        x, u = point[:n], point[n:]
        J = model.jacobian(x.tolist(), u.tolist())
        if J is None:
            continue
        bad = mismatch(system, model, x, u)
        if bad is not None:
            report.mismatches.append(bad)
            return None
        return float(contraction_norms(to_float(J)[None], S, rows)[0]), point
    return None


def lower_bound(system: DeclaredSystem, model: Model, low: np.ndarray, high: np.ndarray,
                S: np.ndarray | None, rows: np.ndarray, settings: OracleSettings,
                rng: np.random.Generator) -> LowerBound:
    """The largest ``‖S J S⁻¹‖₂`` the oracle can find and verify on box × U.

    Parameters
    ----------
    system : DeclaredSystem
    model : Model
        The same declaration at 60 digits.
    low, high : (n,) arrays
        The state box.
    S : (k, k) array or None
    rows : (k,) int array
    settings : OracleSettings
    rng : numpy.random.Generator

    Returns
    -------
    LowerBound
    """
    n = system.n
    z_low = np.concatenate([low, system.u_low])
    z_high = np.concatenate([high, system.u_high])
    h = steps(low, high)
    report = LowerBound()

    def inward(z: np.ndarray) -> np.ndarray:
        z = z.copy()
        z[..., :n] = _inward(z[..., :n], low, high, h)
        return z

    points = inward(_samples(z_low, z_high, settings.samples, rng))
    with np.errstate(all="ignore"):
        undefined = ~np.all(np.isfinite(system.step(points[:, :n], points[:, n:])), axis=1)
    values = contraction_norms(finite_difference_jacobians(system, points, h), S, rows)
    report.undefined = int(undefined.sum())
    if report.undefined:
        report.undefined_point = points[np.flatnonzero(undefined)[0]].tolist()
    width = z_high - z_low

    def objective(t: np.ndarray) -> float:
        z = inward(z_low + np.clip(t, 0.0, 1.0) * width)
        value = contraction_norms(finite_difference_jacobians(system, z[None], h), S, rows)[0]
        return -float(value) if np.isfinite(value) else 0.0

    candidates = [points[i] for i in np.argsort(values)[::-1][:settings.verify]
                  if np.isfinite(values[i])]
    found = []
    safe = np.where(width > 0, width, 1.0)
    for start in candidates[:settings.starts]:
        t0 = (start - z_low) / safe
        result = minimize(objective, t0, method="L-BFGS-B", bounds=[(0.0, 1.0)] * t0.size,
                          options={"maxiter": settings.local_iterations, "eps": 1e-7})
        found.append((result.fun, result.x))
    if found:
        # Nelder-Mead from the best: where J is piecewise constant L-BFGS-B sees a zero
        # gradient and stops; a simplex still moves between the pieces
        best_t = min(found, key=lambda item: item[0])[1]
        simplex = np.vstack([best_t, np.clip(best_t + 0.05 * np.eye(best_t.size), 0.0, 1.0)])
        result = minimize(objective, best_t, method="Nelder-Mead",
                          options={"maxfev": 40 * best_t.size, "initial_simplex": simplex})
        found.append((result.fun, result.x))
    refined = [inward(z_low + np.clip(t, 0.0, 1.0) * width) for _, t in
               sorted(found, key=lambda item: item[0])]
    for z in refined + candidates:
        value = -objective((z - z_low) / safe)
        if value > report.fd_value:
            report.fd_value, report.fd_point = value, z.tolist()
    def snapped(z: np.ndarray) -> np.ndarray:
        # the stencil kept the search h inside the box; J itself is verified on the boundary,
        # where a pole just outside the box makes it largest
        z = z.copy()
        x = z[:n]
        z[:n] = np.where(x - low <= 2.5 * h, low, np.where(high - x <= 2.5 * h, high, x))
        return z

    seen: set[tuple[float, ...]] = set()
    chosen = (refined + candidates)[:2 * settings.verify]
    for z in chosen + [snapped(z) for z in chosen]:
        key = tuple(np.round((z - z_low) / safe, 9))
        if key in seen:
            continue
        seen.add(key)
        verified = _verified(system, model, z, z_low, z_high, S, rows, rng, report)
        if verified is not None and verified[0] > report.value:
            report.value, report.point = verified[0], verified[1].tolist()
    if report.fd_point is not None:
        # a central difference above every verified value is explained where J is verified
        verified = _verified(system, model, np.array(report.fd_point), z_low, z_high, S, rows,
                             rng, report)
        report.fd_point_value = None if verified is None else verified[0]
    return report


# --- secants --------------------------------------------------------------------------------

@dataclass
class Secant:
    """The largest verified secant ratio ``‖S (f(x) - f(y))‖ / ‖S (x - y)‖``.

    Attributes
    ----------
    value : float
        −inf if no pair verified.
    x, y, u : list of float or None
        The pair (the same input).
    undefined_between : bool
        Whether f is undefined somewhere on the best pair's segment (then the ratio says
        nothing about a Lipschitz constant of a continuous f).
    """

    value: float = -np.inf
    x: list[float] | None = None
    y: list[float] | None = None
    u: list[float] | None = None
    undefined_between: bool = False


def secant_bound(system: DeclaredSystem, model: Model, low: np.ndarray, high: np.ndarray,
                 S: np.ndarray | None, rows: np.ndarray, settings: OracleSettings,
                 rng: np.random.Generator) -> Secant:
    """The largest secant ratio of f over the box (pairs differing in ``rows`` only).

    Parameters
    ----------
    system : DeclaredSystem
    model : Model
    low, high : (n,) arrays
    S : (k, k) array or None
    rows : (k,) int array
    settings : OracleSettings
    rng : numpy.random.Generator

    Returns
    -------
    Secant
    """
    n, count = system.n, settings.secant_pairs
    width = high - low
    half = count // 2
    x = rng.uniform(low, high, (count, n))
    x[half:half + 4] = (low + high) / 2  # the centre: a switch at exactly 0 is often there
    u = rng.uniform(system.u_low, system.u_high, (count, system.p))
    y = rng.uniform(low, high, (count, n))
    close = slice(half, count)
    distance = 10 ** rng.uniform(-5, -1, (count, 1))
    y[close] = np.clip(x[close] + (distance * width * rng.uniform(-1, 1, (count, n)))[close],
                       low, high)
    others = np.setdiff1d(np.arange(n), rows)
    y[:, others] = x[:, others]
    S_, _ = _factor(S, rows.size)
    with np.errstate(all="ignore"):
        fx, fy = np.asarray(system.step(x, u)), np.asarray(system.step(y, u))
        num = np.linalg.norm((fx - fy)[:, rows] @ S_.T, axis=1)
        den = np.linalg.norm((x - y)[:, rows] @ S_.T, axis=1)
        ratio = np.where(den > 0, num / den, -np.inf)
    ratio[~np.isfinite(ratio)] = -np.inf
    report = Secant()
    for i in np.argsort(ratio)[::-1][:3]:
        if not np.isfinite(ratio[i]):
            break
        difference = model.difference(x[i], y[i], u[i])
        if difference is None:
            continue
        df = np.array([float(v) for v in difference])[rows]
        dx = np.array([float(mpf(p) - mpf(q)) for p, q in zip(x[i], y[i], strict=True)])[rows]
        value = float(np.linalg.norm(S_ @ df) / np.linalg.norm(S_ @ dx))
        if value > report.value:
            t = np.linspace(0.0, 1.0, 33)[:, None]
            segment = x[i] + t * (y[i] - x[i])
            with np.errstate(all="ignore"):
                defined = np.isfinite(system.step(segment, np.repeat(u[i][None], 33, 0))).all()
            report = Secant(value, x[i].tolist(), y[i].tolist(), u[i].tolist(),
                            not bool(defined))
    return report


# --- enclosures -----------------------------------------------------------------------------

@dataclass
class EnclosureReport:
    """Containment of 60-digit values of f and J in the tapes' enclosures.

    Attributes
    ----------
    checked : int
        Values compared.
    misses : list of dict
        Values outside their enclosure by more than the tolerance (violations).
    ulp_misses : list of dict
        Values outside by less (at most a few kept).
    ulp_count : int
        How many values were outside by less.
    nan_ends : int
        Enclosure ends that are NaN (no bound rather than a wrong one).
    unsupported : str or None
        The message of an operation ``enclose`` has no extension for.
    """

    checked: int = 0
    misses: list[dict[str, Any]] = field(default_factory=list)
    ulp_misses: list[dict[str, Any]] = field(default_factory=list)
    ulp_count: int = 0
    nan_ends: int = 0
    unsupported: str | None = None


def _sub_boxes(low: np.ndarray, high: np.ndarray, count: int, rng: np.random.Generator
               ) -> tuple[np.ndarray, np.ndarray]:
    """The whole box, ``count`` random sub-boxes (relative sizes 1e-6..1) and a point."""
    d = low.size
    width = high - low
    size = 10 ** rng.uniform(-6, 0, (count, d)) * width
    start = low + rng.uniform(0, 1, (count, d)) * (width - size)
    point = rng.uniform(low, high)
    return (np.vstack([low, start, point]), np.vstack([high, start + size, point]))


def _misses(values: list[Any], lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """How far each value lies outside ``[lo, hi]`` (<= 0 inside; a NaN end bounds nothing
    and is not a miss)."""
    out = np.empty(len(values))
    for k, v in enumerate(values):
        below = mpf(float(lo[k])) - v if np.isfinite(lo[k]) else -1
        above = v - mpf(float(hi[k])) if np.isfinite(hi[k]) else -1
        out[k] = float(max(below, above)) if not (np.isnan(lo[k]) or np.isnan(hi[k])) else -1
    return out


def _tolerance(values: list[Any], settings: OracleSettings) -> tuple[np.ndarray, np.ndarray]:
    """(noise floor, violation threshold) per value."""
    scale = 1 + np.abs(np.array([float(v) for v in values]))
    return _NOISE * scale, settings.enclosure_rel * scale


def _compare(values: list[Any], lo: np.ndarray, hi: np.ndarray, tape: str, n: int,
             where: dict[str, Any], settings: OracleSettings, report: EnclosureReport) -> None:
    report.checked += len(values)
    report.nan_ends += int(np.isnan(lo).sum() + np.isnan(hi).sum())
    misses = _misses(values, lo, hi)
    noise, allowed = _tolerance(values, settings)
    for k in np.flatnonzero(misses > noise):
        entry = [int(k)] if tape == "f" else [int(k % n), int(k // n)]  # J: column-major
        record = dict(where, tape=tape, entry=entry, value=str(values[k]), enclosure=[
            float(lo[k]), float(hi[k])], miss=float(misses[k]))
        if misses[k] > allowed[k]:
            report.misses.append(record)
        else:
            report.ulp_count += 1
            if len(report.ulp_misses) < 3:
                report.ulp_misses.append(record)


def _compare_pieces(values: list[Any], lo: np.ndarray, hi: np.ndarray, tape: str,
                    where: dict[str, Any], settings: OracleSettings,
                    report: EnclosureReport) -> None:
    """Some piece of the point's box must hold the whole vector (the piece the point is in)."""
    if lo.shape[0] == 0:
        report.misses.append(dict(where, tape=f"pieces_{tape}", pieces=0, value=[
            str(v) for v in values], miss=float("inf")))
        return
    _, allowed = _tolerance(values, settings)
    excess = np.array([np.max(_misses(values, a, b) - allowed) for a, b in zip(lo, hi,
                                                                                strict=True)])
    if np.min(excess) > 0:
        best = int(np.argmin(excess))
        report.misses.append(dict(where, tape=f"pieces_{tape}", pieces=int(lo.shape[0]),
                                  value=[str(v) for v in values],
                                  closest_piece=[lo[best].tolist(), hi[best].tolist()],
                                  miss=float(np.min(excess))))


def check_enclosures(system: DeclaredSystem, model: Model, low: np.ndarray, high: np.ndarray,
                     settings: OracleSettings, rng: np.random.Generator) -> EnclosureReport:
    """Whether ``enclose`` on the tapes of f and ∂f/∂x holds 60-digit values at points.

    Parameters
    ----------
    system : DeclaredSystem
    model : Model
    low, high : (n,) arrays
        The state box (sub-boxes are drawn in box × U).
    settings : OracleSettings
    rng : numpy.random.Generator

    Returns
    -------
    EnclosureReport
    """
    n = system.n
    report = EnclosureReport()
    tapes = system.jacobian_tapes()
    box_lo, box_hi = _sub_boxes(np.concatenate([low, system.u_low]),
                                np.concatenate([high, system.u_high]),
                                settings.enclosure_boxes, rng)
    try:
        with np.errstate(all="ignore"):
            f_lo, f_hi, _ = intervals.enclose(tapes.successor, box_lo, box_hi)
            j_lo, j_hi, _ = intervals.enclose(tapes.jacobian, box_lo, box_hi)
            # the piecewise enclosures the certificate bounds J with, where the code has them
            pieces = getattr(intervals, "enclose_pieces", None)
            piecewise = None if pieces is None else (pieces(tapes.successor, box_lo, box_hi),
                                                     pieces(tapes.jacobian, box_lo, box_hi))
    except intervals.UnsupportedOperation as error:
        report.unsupported = str(error)
        return report
    for b in range(box_lo.shape[0]):
        count = 1 if np.all(box_lo[b] == box_hi[b]) else settings.points_per_box
        for _ in range(count):
            z = rng.uniform(box_lo[b], box_hi[b])
            x, u = z[:n].tolist(), z[n:].tolist()
            where = {"box_low": box_lo[b].tolist(), "box_high": box_hi[b].tolist(),
                     "x": x, "u": u}
            values = model.precise(x, u)
            if values is None:
                continue
            J = model.jacobian(x, u)
            flat = None if J is None else [J[k % n][k // n] for k in range(n * n)]
            _compare(values, f_lo[b], f_hi[b], "f", n, where, settings, report)
            if flat is not None:
                _compare(flat, j_lo[b], j_hi[b], "J", n, where, settings, report)
            if piecewise is None:
                continue
            (pf_lo, pf_hi, f_owner), (pj_lo, pj_hi, j_owner) = piecewise
            mine = f_owner == b
            _compare_pieces(values, pf_lo[mine], pf_hi[mine], "f", where, settings, report)
            if flat is not None:
                mine = j_owner == b
                _compare_pieces(flat, pj_lo[mine], pj_hi[mine], "J", where, settings, report)
    return report
