"""The composition root: a validated :class:`~pipeline.config.RunConfig` -> a run's objects.

:mod:`pipeline.config` says what a run asks for; this module builds it: the system, its noise,
the bound resolved into a tube and a Lipschitz constant (:mod:`pipeline.bounds`), the erosion
the controller uses and a factory for the controller itself. The tasks, the bench and the
reports call these functions; nothing below this layer reads a ``RunConfig``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipeline import bounds, tubes
from pipeline.config import NoiseConfig, RunConfig, SystemConfig
from pipeline.erosion import Erosion, erosion_of
from pipeline.errors import ParameterError
from pipeline.metric import Metric
from pipeline.mpc import Controller, StabiliserOnly, controller_class
from pipeline.noise import GaussianNoise, NoiseModel
from pipeline.noise import build as build_noise_model
from pipeline.sinks.metric_cache import metric_cache
from pipeline.systems import System

__all__ = ["ControllerFactory", "Model", "at_delta", "build_controller_factory", "build_model",
           "build_noise", "build_system", "resolve_bound"]


def build_system(cfg: SystemConfig) -> System:
    """The :class:`~pipeline.systems.System` a config describes."""
    return cfg.build()


def build_noise(cfg: NoiseConfig, system: SystemConfig, n: int) -> tuple[NoiseModel, str]:
    """The noise model and a label saying where its scale came from."""
    variance = system.noise_variance[cfg.reading]
    if cfg.kind == "gaussian":
        if cfg.variance is not None:
            return build_noise_model("gaussian", n, variance=cfg.variance), "given"
        return build_noise_model("gaussian", n, variance=variance), f"paper {cfg.reading}"
    if cfg.half_width is not None:
        return build_noise_model("uniform", n, half_width=cfg.half_width), "given"
    return (build_noise_model("uniform", n, half_width=math.sqrt(variance)),
            f"paper {cfg.reading} (same σ)")


@dataclass(frozen=True)
class Model:
    """The system, its noise and the bound a run uses, resolved, with their sources."""

    system: System
    noise: NoiseModel
    noise_source: str
    #: The Lipschitz constant the tube uses.
    L: float
    lipschitz_source: str
    #: The run's tube at its δ and T.
    tube: tubes.Tube
    #: The contraction metric whose norm the tube is measured in (None: Euclidean).
    metric: Metric | None = None

    @functools.cached_property
    def erosion(self) -> Erosion:
        """How deep the tube erodes the safe set (its radii in its own norm); one object per
        model (an Erosion compares by identity)."""
        return erosion_of(self.tube)


def resolve_bound(cfg: RunConfig, system: System, sigma: float,
                  covariance: np.ndarray | None = None) -> bounds.ResolvedBound:
    """Resolve ``cfg``'s bound for ``system`` at ``cfg``'s δ and T (``covariance``: the
    noise's, when it is Gaussian)."""
    metric_settings = cfg.bound.options.get("metric")
    cache = metric_cache(metric_settings) if metric_settings is not None else None
    request = bounds.BoundRequest(
        system=system, sigma=sigma, T=cfg.T, delta=cfg.delta, lipschitz=cfg.lipschitz,
        region=(cfg.system.lipschitz_low, cfg.system.lipschitz_high), seed=cfg.seed,
        system_key=cfg.system.cache_key(), metric_cache=cache, certificate=cfg.certificate,
        covariance=covariance)
    for line in region_warnings(system, cfg.system):
        print(line, file=sys.stderr, flush=True)
    return bounds.get(cfg.bound.name).resolve(request, cfg.bound.options)


def region_warnings(system: System, cfg: SystemConfig) -> list[str]:
    """One line for each of x0 and the goal that ``system.lipschitz_region`` leaves out: L
    (sampled or certified) says nothing about the dynamics there, so a tube built on it is
    not a bound for a trajectory that starts or ends there."""
    low, high = np.asarray(cfg.lipschitz_low, float), np.asarray(cfg.lipschitz_high, float)
    goal = getattr(system, "goal", None)
    lines = []
    for label, point in (("x0", cfg.x0), ("the goal", goal)):
        if point is None:
            continue
        point = np.asarray(point, dtype=float)
        if point.shape != low.shape:
            continue
        outside = np.flatnonzero((point < low) | (point > high))
        if outside.size:
            names, i = system.state_names, int(outside[0])
            lines.append(f"warning: system.lipschitz_region leaves out {label} "
                         f"({names[i]} = {point[i]:.6g} outside [{low[i]:.6g}, "
                         f"{high[i]:.6g}]): its L does not hold there")
    return lines


def build_model(cfg: RunConfig) -> Model:
    """Build the system and noise of ``cfg`` and resolve its bound (tube and L)."""
    system = build_system(cfg.system)
    noise, noise_source = build_noise(cfg.noise, cfg.system, system.n)
    resolved = resolve_bound(cfg, system, noise.sigma, gaussian_covariance(noise))
    radii = np.asarray(resolved.tube.radii, dtype=float)
    if not np.all(np.isfinite(radii)):
        # an infinite tube guarantees nothing: never run (or report) it as a guarantee
        t = int(np.argmax(~np.isfinite(radii)))
        raise ParameterError("bound", cfg.bound.name, f"a finite tube (r_{t} = {radii[t]} with "
                             f"L = {resolved.L:.6g}, σ = {noise.sigma:.4g}, T = {cfg.T}: "
                             f"{resolved.lipschitz_source[:120]})")
    return Model(system=system, noise=noise, noise_source=noise_source, L=resolved.L,
                 lipschitz_source=resolved.lipschitz_source, tube=resolved.tube,
                 metric=resolved.metric)


def gaussian_covariance(noise: NoiseModel) -> np.ndarray | None:
    """The covariance of Gaussian noise (None for any other noise)."""
    return noise.cov if isinstance(noise, GaussianNoise) else None


def at_delta(cfg: RunConfig, delta: float) -> RunConfig:
    """``cfg`` at another δ (everything else equal)."""
    return dataclasses.replace(cfg, delta=float(delta))


#: Makes the run's controller (a fresh one per worker process).
ControllerFactory = Callable[[], Controller]


def build_controller_factory(cfg: RunConfig, model: Model,
                             erosion: Erosion | None = None) -> ControllerFactory:
    """A factory of ``cfg``'s controller: the set-erosion MPC (its ``mpc.scheme``) or the
    stabiliser alone.

    The MPC's solver runs single-threaded: the Monte Carlo's processes are the parallelism,
    and the same setting everywhere keeps results independent of the number of workers.
    """
    if cfg.controller == "stabiliser":
        return _Factory(StabiliserOnly, (model.system,))
    erosion = model.erosion if erosion is None else erosion
    settings = cfg.mpc_settings
    return _Factory(controller_class(settings), (model.system, cfg.closed_loop_scenario, erosion,
                                                 settings.single_threaded()))


@dataclass(frozen=True)
class _Factory:
    """A picklable ``lambda: kind(*args)`` (worker processes receive it)."""

    kind: type
    args: tuple

    def __call__(self) -> Controller:
        return self.kind(*self.args)
