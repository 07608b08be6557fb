"""The tube-comparison task: every bound's radius curve, and the path width each needs vs δ."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline import lipschitz, tubes
from pipeline.config import RunConfig, build_noise, build_system
from pipeline.errors import ParameterError
from pipeline.provenance import git_commit, package_versions
from pipeline.simulate import error_norms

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
    L : float
    lipschitz_source : str
    sigma : float
    noise : str
    noise_source : str
    """

    tubes: dict[str, tubes.Tube]
    curves: pd.DataFrame
    widths: pd.DataFrame
    L: float
    lipschitz_source: str
    sigma: float
    noise: str
    noise_source: str


def compare(cfg: RunConfig) -> TubeComparison:
    """Compute the tubes of ``cfg.tubes.compare`` for the configured system, noise, δ and T.

    The empirical tube uses stabiliser-only (u = 0) rollouts from ``x0`` with the configured
    noise; it is the ground truth for that policy only, and is left out of the width panel
    for δ below ``1 / empirical_samples``.
    """
    if cfg.tubes is None:
        raise ValueError("compare() needs a config with task 'tubes'")
    system = build_system(cfg.system)
    noise, noise_source = build_noise(cfg.noise, cfg.system, system.n)
    L, source = lipschitz.resolve(
        cfg.lipschitz, system,
        lambda: lipschitz.estimate(system, cfg.system.lipschitz_low, cfg.system.lipschitz_high,
                                   seed=cfg.seed),
    )
    common = {"L": L, "sigma": noise.sigma, "n": system.n, "T": cfg.T}
    norms = None
    if "empirical" in cfg.tubes.compare:
        rng = np.random.default_rng(cfg.seed)
        norms = error_norms(system, noise, np.asarray(cfg.system.x0), cfg.T,
                            cfg.tubes.empirical_samples, rng)

    def tube_at(name: str, delta: float) -> tubes.Tube | None:
        if name == "empirical":
            if norms.shape[0] * delta < 1.0:
                return None
            return tubes.compute(name, delta=delta, errors=norms, **common)
        options = cfg.bound.options() if name == cfg.bound.name else {}
        return tubes.compute(name, delta=delta, **options, **common)

    at_delta = {}
    for name in cfg.tubes.compare:
        tube = tube_at(name, cfg.delta)
        if tube is None:
            raise ParameterError(
                "tubes.empirical_samples", cfg.tubes.empirical_samples,
                f"at least 1/delta = {int(np.ceil(1 / cfg.delta))} for the empirical tube")
        at_delta[name] = tube

    commit, version = git_commit(), package_versions()["erosion-mpc"]
    curves = pd.concat(
        [
            pd.DataFrame({
                "system": system.name, "bound": name,
                "trajectory_level": tube.trajectory_level, "guaranteed": tube.guaranteed,
                "t": np.arange(cfg.T + 1), "radius": tube.radii, "delta": cfg.delta,
                "L": L, "lipschitz_source": source, "sigma": noise.sigma,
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
    for name in cfg.tubes.compare:
        for delta in cfg.tubes.delta_grid():
            tube = tube_at(name, float(delta))
            if tube is not None:
                rows.append({"system": system.name, "bound": name,
                             "trajectory_level": tube.trajectory_level, "delta": float(delta),
                             "width": 2.0 * tube.max_radius, "L": L, "sigma": noise.sigma,
                             "T": cfg.T})
    return TubeComparison(tubes=at_delta, curves=curves, widths=pd.DataFrame(rows), L=L,
                          lipschitz_source=source, sigma=noise.sigma, noise=noise.describe(),
                          noise_source=noise_source)
