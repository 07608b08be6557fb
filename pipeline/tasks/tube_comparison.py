"""The tube-comparison task: every bound's radius curve, and the path width each needs vs δ."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline import tubes
from pipeline.assemble import build_model
from pipeline.config import RunConfig
from pipeline.errors import ParameterError
from pipeline.provenance import git_commit, package_versions
from pipeline.sim.rollout import error_norms
from pipeline.sim.statistics import clopper_pearson, tube_coverage

__all__ = ["TubeComparison", "compare"]


@dataclass(frozen=True)
class TubeComparison:
    """Result of :func:`compare`.

    Attributes
    ----------
    tubes : dict[str, Tube]
        Each compared bound's tube at the run's δ.
    curves : pandas.DataFrame
        One row per (bound, t), in :data:`pipeline.sinks.parquet.TUBE_SCHEMA`.
    widths : pandas.DataFrame
        One row per (bound, δ) of the grid, in :data:`pipeline.sinks.parquet.WIDTH_SCHEMA`.
    summary : pandas.DataFrame
        One row per bound, in :data:`pipeline.sinks.parquet.SUMMARY_SCHEMA`: the tube at δ
        and how often independent stabiliser-only rollouts stayed inside it.
    L : float
    lipschitz_source : str
    sigma : float
        The noise's sub-Gaussian parameter in the norm of the rows (σ_M for a metric).
    noise : str
    noise_source : str
    """

    tubes: dict[str, tubes.Tube]
    curves: pd.DataFrame
    widths: pd.DataFrame
    summary: pd.DataFrame
    L: float
    lipschitz_source: str
    sigma: float
    noise: str
    noise_source: str


def compare(cfg: RunConfig) -> TubeComparison:
    """Compute the tubes of ``settings.compare`` for the configured system, noise, δ and T.

    Stabiliser-only (u = 0) rollouts from ``x0`` with the configured noise serve twice, from
    independent seed streams: one set fits the empirical tube (the ground truth for that
    policy only; left out of the width panel for δ below ``1 / empirical_samples``), the other
    checks every bound's coverage. Under u = 0 the error obeys the open-loop f, so a bound
    whose L is valid must cover these rollouts with probability >= 1 - δ.

    With a bound whose tube has its own norm (``liu_metric``, ``liu_certified``: a metric
    M; ``prs``: the stationary covariance's inverse) every row is in that norm: each formula
    with the L in it and σ_W = sqrt(λ_max(W)) σ, each coverage measured as ``sqrt(eᵀ W e)``
    (the ``norm`` column says which), and the run's own tube is a row too.
    """
    settings = cfg.tubes_settings
    model = build_model(cfg)
    system, noise, noise_source = model.system, model.noise, model.noise_source
    L, source = model.L, model.lipschitz_source
    # one norm for every row, with its own constants: a metric bound's L_M holds for
    # z = M^½ e, whose noise is sub-Gaussian with σ_M² = λ_max(M) σ², so every formula is
    # evaluated for z and every coverage check measures sqrt(eᵀ M e) (never L_M with the
    # Euclidean σ and norm)
    weight = model.tube.weight
    sigma = noise.sigma if weight is None else \
        noise.sigma * float(np.sqrt(np.linalg.eigvalsh(weight).max()))
    if weight is None:
        norm = "euclidean"
    elif model.metric is not None:
        norm = f"metric M (cond {model.metric.condition:.3g})"
    else:
        norm = f"{cfg.bound.name}'s W (cond {np.linalg.cond(weight):.3g})"
    common: dict[str, Any] = {"L": L, "sigma": sigma, "n": system.n, "T": cfg.T}
    fit_rng, check_rng = (np.random.default_rng(s)
                          for s in np.random.SeedSequence(cfg.seed).spawn(2))
    x0 = np.asarray(cfg.system.x0)
    samples = settings.empirical_samples
    norms = error_norms(system, noise, x0, cfg.T, samples, fit_rng, weight=weight)
    check_norms = error_norms(system, noise, x0, cfg.T, samples, check_rng, weight=weight)

    def tube_at(name: str, delta: float) -> tubes.Tube | None:
        options = cfg.bound.formula_options() if name == cfg.bound.name else {}
        if tubes.needs_samples(name):  # an estimate: N samples say nothing below δ = 1/N
            if norms.shape[0] * delta < 1.0:
                return None
            options = {**options, "errors": norms}
        return tubes.compute(name, delta=delta, **options, **common)

    at_delta = {}
    for name in settings.compare:
        tube = tube_at(name, cfg.delta)
        if tube is None:
            raise ParameterError(
                "tubes.empirical_samples", settings.empirical_samples,
                f"at least 1/delta = {int(np.ceil(1 / cfg.delta))} for the empirical tube")
        at_delta[name] = tube
    if cfg.bound.name not in at_delta:
        # the run's own bound (a metric's, prs) beside the formulas, in the same norm
        at_delta[cfg.bound.name] = model.tube

    commit, version = git_commit(), package_versions()["erosion-mpc"]
    curves = pd.concat(
        [
            pd.DataFrame({
                "system": system.name, "bound": name,
                "trajectory_level": tube.trajectory_level, "guaranteed": tube.guaranteed,
                "t": np.arange(cfg.T + 1), "radius": tube.radii, "delta": cfg.delta,
                "L": L, "lipschitz_source": source, "sigma": sigma, "norm": norm,
                "noise": noise.describe(), "noise_source": noise_source, "n": system.n,
                "T": cfg.T, "eps": tube.params.get("eps", np.nan),
                "dt": tube.params.get("dt"), "seed": cfg.seed, "git_commit": commit,
                "package_version": version,
            })
            for name, tube in at_delta.items()
        ],
        ignore_index=True,
    )
    curves["dt"] = curves["dt"].astype("Int32")
    rows = []
    for name in settings.compare:
        for delta in settings.delta_grid():
            tube = tube_at(name, float(delta))
            if tube is not None:
                rows.append({"system": system.name, "bound": name,
                             "trajectory_level": tube.trajectory_level, "delta": float(delta),
                             "width": 2.0 * tube.max_radius, "L": L, "sigma": sigma,
                             "T": cfg.T})
    return TubeComparison(tubes=at_delta, curves=curves, widths=pd.DataFrame(rows),
                          summary=_summary(system.name, at_delta, check_norms, L, source,
                                           sigma, noise.describe(), norm), L=L,
                          lipschitz_source=source, sigma=sigma, noise=noise.describe(),
                          noise_source=noise_source)


def _summary(system: str, at_delta: dict[str, tubes.Tube], norms: np.ndarray, L: float,
             source: str, sigma: float, noise: str, norm: str) -> pd.DataFrame:
    """One row per bound: its tube at δ and its coverage of the check rollouts."""
    rows = []
    n_samples = norms.shape[0]
    for name, tube in at_delta.items():
        inside_all, inside_per_t = tube_coverage(norms, tube.radii)
        # a trajectory-level bound promises the all-t event; a per-time bound each instant
        inside = inside_all if tube.trajectory_level else int(inside_per_t.min())
        low, high = clopper_pearson(inside, n_samples)
        rows.append({
            "system": system, "bound": name, "trajectory_level": tube.trajectory_level,
            "guaranteed": tube.guaranteed, "delta": tube.delta, "r_T": float(tube.radii[-1]),
            "max_radius": tube.max_radius, "width": 2.0 * tube.max_radius,
            "eps": tube.params.get("eps", np.nan), "dt": tube.params.get("dt"), "L": L,
            "lipschitz_source": source, "sigma": sigma, "norm": norm, "noise": noise,
            "check_samples": n_samples, "coverage_all_t": inside_all / n_samples,
            "coverage_worst_t": float(inside_per_t.min()) / n_samples,
            "coverage_ci_low": low, "coverage_ci_high": high,
            # the data reject "coverage >= 1 - δ" only when the whole 95% interval lies below
            "coverage_verdict": "consistent" if high >= 1.0 - tube.delta else "violated",
        })
    frame = pd.DataFrame(rows)
    frame["dt"] = frame["dt"].astype("Int32")
    return frame
