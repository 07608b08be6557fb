"""The run schema: typed, documented settings, validated before any work starts.

Hydra composes ``conf/``; :func:`parse` turns the composed mapping into frozen dataclasses and
checks every value, raising :class:`~pipeline.errors.ParameterError` (one line: field, value,
allowed range). Everything below the entry point takes these objects, never a ``DictConfig``,
so the library is usable from a notebook without Hydra.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline import tubes
from pipeline.errors import ParameterError, check_range, check_vector
from pipeline.metric import Metric, MetricSettings, fit_metrics, metric_tube, select_metric
from pipeline.mpc import CostSpec, MPCSettings
from pipeline.noise import NoiseModel
from pipeline.noise import build as build_noise_model
from pipeline.scenarios import Scenario, parse_scenario
from pipeline.systems import SYSTEMS, System
from pipeline.systems import build as build_system_model

__all__ = [
    "BoundConfig",
    "Model",
    "NoiseConfig",
    "RunConfig",
    "SystemConfig",
    "TubesConfig",
    "build_model",
    "build_noise",
    "build_system",
    "parse",
    "parse_system",
]

TASKS = ("tubes", "mpc")
NOISE_READINGS = ("literal", "eta_squared")
#: The ellipsoidal tube of a fitted contraction metric (:mod:`pipeline.metric`).
METRIC_BOUND = "liu_metric"


@dataclass(frozen=True)
class SystemConfig:
    """Which system, with which parameters."""

    #: Registered system name (``unicycle``, ``quadrotor``, ``linear``).
    name: str
    #: The system's default horizon (the paper's).
    T: int
    #: Initial state ``x0`` (length n).
    x0: tuple[float, ...]
    #: Constructor parameters of the system class.
    params: Mapping[str, Any]
    #: The variance under each reading of the paper's noise (THEORY section 9).
    noise_variance: Mapping[str, float]
    #: State box ``(low, high)`` for sampled Lipschitz estimates.
    lipschitz_low: tuple[float, ...]
    lipschitz_high: tuple[float, ...]


@dataclass(frozen=True)
class NoiseConfig:
    """The disturbance model."""

    #: ``gaussian`` or ``uniform``.
    kind: str
    #: The paper reading that sets the scale when no explicit value is given.
    reading: str
    #: Gaussian variance per coordinate (overrides ``reading``).
    variance: float | None
    #: Uniform half-width per coordinate (overrides ``reading``).
    half_width: float | None


@dataclass(frozen=True)
class BoundConfig:
    """The tube bound the controller erodes with."""

    #: Registered bound name.
    name: str
    #: ``liu``'s ε in (0, 1); None: optimised.
    eps: float | None = None
    #: ``liu``'s window Δt in 1..T; None: chosen to minimise ``max_t r_t``.
    dt: int | None = None
    #: ``liu_metric``: how the contraction metric is sampled and fitted.
    metric: MetricSettings | None = None

    def options(self) -> dict[str, Any]:
        """Keyword options for :func:`pipeline.tubes.compute` (only the ones the bound takes)."""
        if self.name not in ("liu", METRIC_BOUND):
            return {}
        return {k: v for k, v in (("eps", self.eps), ("dt", self.dt)) if v is not None}


@dataclass(frozen=True)
class TubesConfig:
    """The tube-comparison task."""

    #: Bounds to compare (registered names).
    compare: tuple[str, ...]
    #: The δ grid of the width-vs-δ panel: log-spaced from ``delta_min`` to ``delta_max``.
    delta_min: float
    delta_max: float
    delta_points: int
    #: Number of stabiliser-only error samples for the empirical tube.
    empirical_samples: int
    #: A path width to mark on the width panel (e.g. the paper's d_min); None: none.
    reference_width: float | None

    def delta_grid(self) -> np.ndarray:
        """The log-spaced δ values, from large to small."""
        return np.logspace(math.log10(self.delta_max), math.log10(self.delta_min),
                           self.delta_points)


@dataclass(frozen=True)
class RunConfig:
    """A fully validated run."""

    task: str
    seed: int
    delta: float
    T: int
    #: ``paper``, ``estimated`` or a number >= 0.
    lipschitz: str | float
    system: SystemConfig
    noise: NoiseConfig
    bound: BoundConfig
    tubes: TubesConfig | None = field(default=None)
    #: The scenario (task ``mpc``).
    scenario: Scenario | None = field(default=None)
    #: The controller settings (task ``mpc``).
    mpc: MPCSettings | None = field(default=None)
    #: Simulate with noise (False: the noise-free closed loop, X = x).
    noisy: bool = True
    #: ``mpc`` (the set-erosion MPC) or ``stabiliser`` (u = 0, for comparison).
    controller: str = "mpc"
    #: Number of closed-loop trajectories (Monte Carlo when > 1).
    n_trajectories: int = 1
    #: Worker processes for the Monte Carlo.
    workers: int = 1
    #: Trajectories drawn in the recording (the first ones).
    record_trajectories: int = 20
    #: Record an unsatisfiable set-up (Assumption 3.1 fails for this tube) as an infeasible
    #: run instead of stopping with an error (for feasibility sweeps).
    record_setup_errors: bool = False


def _get(mapping: Mapping[str, Any], key: str, prefix: str) -> Any:
    if not isinstance(mapping, Mapping):
        raise ParameterError(prefix.rstrip("."), mapping, "a mapping")
    if key not in mapping:
        raise ParameterError(f"{prefix}{key}", None, "a value (missing)")
    return mapping[key]


def _vector(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    return tuple(check_vector(name, value, length).tolist())


def _optional(value: Any, check) -> Any:
    return None if value is None else check(value)


def parse_system(raw: Mapping[str, Any]) -> SystemConfig:
    """Validate the ``system`` block of a config (one file of ``conf/system``)."""
    name = _get(raw, "name", "system.")
    if name not in SYSTEMS:
        raise ParameterError("system", name, f"one of {', '.join(sorted(SYSTEMS))}")
    params = dict(_get(raw, "params", "system."))
    try:
        system = build_system_model(name, **params)  # validates the parameters
    except ParameterError as exc:  # name the field by its path in the config
        raise ParameterError(exc.field.replace("system.", "system.params.", 1), exc.value,
                             exc.allowed) from None
    T = check_range("system.T", _get(raw, "T", "system."), low=1, integer=True)
    x0 = _vector("system.x0", _get(raw, "x0", "system."), system.n)
    variances = _get(raw, "noise_variance", "system.")
    for reading in NOISE_READINGS:
        check_range(f"system.noise_variance.{reading}", _get(variances, reading,
                    "system.noise_variance."), low=0.0, low_open=True)
    region = _get(raw, "lipschitz_region", "system.")
    low = _vector("system.lipschitz_region.low", _get(region, "low", "system.lipschitz_region."),
                  system.n)
    high = _vector("system.lipschitz_region.high", _get(region, "high", "system.lipschitz_region."),
                   system.n)
    if any(lo > hi for lo, hi in zip(low, high, strict=True)):
        raise ParameterError("system.lipschitz_region", {"low": low, "high": high},
                             "low <= high in every coordinate")
    return SystemConfig(name=name, T=T, x0=x0, params=params,
                        noise_variance={k: float(variances[k]) for k in NOISE_READINGS},
                        lipschitz_low=low, lipschitz_high=high)


def _parse_noise(raw: Mapping[str, Any]) -> NoiseConfig:
    kind = _get(raw, "kind", "noise.")
    if kind not in ("gaussian", "uniform"):
        raise ParameterError("noise.kind", kind, "one of gaussian, uniform")
    reading = raw.get("reading", "eta_squared")
    if reading not in NOISE_READINGS:
        raise ParameterError("noise.reading", reading, f"one of {', '.join(NOISE_READINGS)}")
    positive = {"low": 0.0, "low_open": True}
    variance = _optional(raw.get("variance"), lambda v: check_range("noise.variance", v,
                                                                    **positive))
    half_width = _optional(raw.get("half_width"), lambda v: check_range("noise.half_width", v,
                                                                        **positive))
    return NoiseConfig(kind=kind, reading=reading, variance=variance, half_width=half_width)


def bound_names() -> tuple[str, ...]:
    """Bounds a run can erode with: the registered ones and the metric tube."""
    return (*tubes.available(), METRIC_BOUND)


def _parse_bound(raw: Mapping[str, Any], T: int) -> BoundConfig:
    name = _get(raw, "name", "bound.")
    if name not in bound_names():
        raise ParameterError("bound", name, f"one of {', '.join(bound_names())}")
    eps = _optional(raw.get("eps"), lambda v: check_range("bound.eps", v, low=0.0, high=1.0,
                                                          low_open=True, high_open=True))
    dt = _optional(raw.get("dt"), lambda v: check_range("bound.dt", v, low=1, high=T,
                                                        integer=True))
    metric = parse_metric(raw.get("metric") or {}) if name == METRIC_BOUND else None
    return BoundConfig(name=name, eps=eps, dt=dt, metric=metric)


def parse_metric(raw: Mapping[str, Any]) -> MetricSettings:
    """Validate ``bound.metric`` (defaults for missing keys) into :class:`MetricSettings`."""
    unknown = sorted(set(raw) - {f.name for f in dataclasses.fields(MetricSettings)})
    if unknown:
        raise ParameterError(f"bound.metric.{unknown[0]}", raw[unknown[0]],
                             "one of the keys states, check_states, conditions, tol, rounds, "
                             "added, cache")
    default = MetricSettings()
    count = {"low": 1, "integer": True}
    conditions = raw.get("conditions", default.conditions)
    if (not isinstance(conditions, Sequence) or isinstance(conditions, str) or not conditions
            or any(isinstance(c, bool) or not isinstance(c, int | float) or not c >= 1
                   for c in conditions)):
        raise ParameterError("bound.metric.conditions", conditions,
                             "a non-empty list of caps κ >= 1 on cond(M)")
    cache = raw.get("cache", default.cache)
    if cache is not None and not isinstance(cache, str):
        raise ParameterError("bound.metric.cache", cache, "a directory path or null")
    return MetricSettings(
        states=check_range("bound.metric.states", raw.get("states", default.states), **count),
        check_states=check_range("bound.metric.check_states",
                                 raw.get("check_states", default.check_states), **count),
        conditions=tuple(float(c) for c in conditions),
        tol=check_range("bound.metric.tol", raw.get("tol", default.tol), low=0.0,
                        low_open=True, high=1.0),
        rounds=check_range("bound.metric.rounds", raw.get("rounds", default.rounds), low=0,
                           integer=True),
        added=check_range("bound.metric.added", raw.get("added", default.added), **count),
        cache=cache)


def _parse_tubes(raw: Mapping[str, Any]) -> TubesConfig:
    compare = _get(raw, "compare", "tubes.")
    if isinstance(compare, str) or not isinstance(compare, Sequence) or not compare:
        raise ParameterError("tubes.compare", compare, "a non-empty list of bound names")
    for name in compare:
        if name not in tubes.available():
            raise ParameterError("tubes.compare", name, f"one of {', '.join(tubes.available())}")
    unit = {"low": 0.0, "high": 1.0, "low_open": True, "high_open": True}
    delta_min = check_range("tubes.delta_min", _get(raw, "delta_min", "tubes."), **unit)
    delta_max = check_range("tubes.delta_max", _get(raw, "delta_max", "tubes."), **unit)
    if delta_min >= delta_max:
        raise ParameterError("tubes.delta_min", delta_min, f"less than tubes.delta_max = "
                             f"{delta_max:g}")
    points = check_range("tubes.delta_points", _get(raw, "delta_points", "tubes."), low=2,
                         integer=True)
    samples = check_range("tubes.empirical_samples", _get(raw, "empirical_samples", "tubes."),
                          low=1, integer=True)
    reference = _optional(raw.get("reference_width"), lambda v: check_range(
        "tubes.reference_width", v, low=0.0, low_open=True))
    return TubesConfig(compare=tuple(compare), delta_min=delta_min, delta_max=delta_max,
                       delta_points=points, empirical_samples=samples, reference_width=reference)


def parse(raw: Mapping[str, Any]) -> RunConfig:
    """Validate a composed config (plain mapping, e.g. ``OmegaConf.to_container``).

    Raises
    ------
    ParameterError
        On the first invalid value, naming the field, the value and what is allowed.
    """
    # a scenario means the closed loop, unless an experiment names the task
    task = raw.get("task") or ("mpc" if raw.get("scenario") else "tubes")
    if task not in TASKS:
        raise ParameterError("task", task, f"one of {', '.join(TASKS)}")
    seed = check_range("seed", _get(raw, "seed", ""), low=0, integer=True)
    delta = check_range("delta", _get(raw, "delta", ""), low=0.0, high=1.0, low_open=True,
                        high_open=True)
    T = check_range("T", _get(raw, "T", ""), low=1, integer=True)
    lipschitz = _get(raw, "lipschitz", "")
    if not (lipschitz in ("paper", "estimated") or (
            isinstance(lipschitz, int | float) and not isinstance(lipschitz, bool))):
        raise ParameterError("lipschitz", lipschitz, "'paper', 'estimated' or a number >= 0")
    if not isinstance(lipschitz, str):
        lipschitz = check_range("lipschitz", lipschitz, low=0.0)
    system = parse_system(_get(raw, "system", ""))
    noise = _parse_noise(_get(raw, "noise", ""))
    bound = _parse_bound(_get(raw, "bound", ""), T)
    tubes_cfg = _parse_tubes(_get(raw, "tubes", "")) if task == "tubes" else None
    scenario = mpc = None
    noisy = True
    if task == "mpc":
        scenario = parse_scenario(_get(raw, "scenario", ""), build_system(system))
        mpc = _parse_mpc(_get(raw, "mpc", ""), len(system.x0), T)
        sim = _get(raw, "sim", "")
        noisy = sim.get("noise", True)
        if not isinstance(noisy, bool):
            raise ParameterError("sim.noise", noisy, "true or false")
        controller = sim.get("controller", "mpc")
        if controller not in ("mpc", "stabiliser"):
            raise ParameterError("sim.controller", controller, "one of mpc, stabiliser")
        extra = {
            "controller": controller,
            "n_trajectories": check_range("sim.n_trajectories", sim.get("n_trajectories", 1),
                                          low=1, integer=True),
            "workers": check_range("sim.workers", sim.get("workers", 1), low=1, integer=True),
            "record_trajectories": check_range("sim.record_trajectories",
                                               sim.get("record_trajectories", 20), low=1,
                                               integer=True),
            "record_setup_errors": sim.get("record_setup_errors", False),
        }
        if not isinstance(extra["record_setup_errors"], bool):
            raise ParameterError("sim.record_setup_errors", extra["record_setup_errors"],
                                 "true or false")
    else:
        extra = {}
    return RunConfig(task=task, seed=seed, delta=delta, T=T, lipschitz=lipschitz, system=system,
                     noise=noise, bound=bound, tubes=tubes_cfg, scenario=scenario, mpc=mpc,
                     noisy=noisy, **extra)


def _parse_mpc(raw: Mapping[str, Any], n: int, T: int) -> MPCSettings:
    import cvxpy

    def number(key: str, **limits) -> float:
        return check_range(f"mpc.{key}", _get(raw, key, "mpc."), **limits)

    positive = {"low": 0.0, "low_open": True}
    cost_raw = _get(raw, "cost", "mpc.")
    kind = _get(cost_raw, "kind", "mpc.cost.")
    if kind == "l1":
        cost = CostSpec("l1", a=check_range("mpc.cost.a", _get(cost_raw, "a", "mpc.cost."),
                                            low=0.0),
                        b=check_range("mpc.cost.b", _get(cost_raw, "b", "mpc.cost."), low=0.0))
    elif kind == "quadratic":
        weights = {}
        for key, length in (("q", n), ("r", None), ("q_terminal", n)):
            values = _vector(f"mpc.cost.{key}", _get(cost_raw, key, "mpc.cost."), length)
            if any(v < 0 for v in values):
                raise ParameterError(f"mpc.cost.{key}", list(values), "non-negative weights")
            weights[key] = values
        cost = CostSpec("quadratic", **weights)
    else:
        raise ParameterError("mpc.cost.kind", kind, "one of l1, quadratic")
    solver = _get(raw, "solver", "mpc.")
    if solver not in cvxpy.installed_solvers():
        raise ParameterError("mpc.solver", solver,
                             f"an installed CVXPY solver: {', '.join(cvxpy.installed_solvers())}")
    backend = raw.get("backend", "direct")
    if backend not in ("direct", "cvxpy"):
        raise ParameterError("mpc.backend", backend, "one of direct, cvxpy")
    solver_options = dict(raw.get("solver_options") or {})
    if backend == "direct":
        if solver != "CLARABEL":
            raise ParameterError("mpc.solver", solver,
                                 "CLARABEL with mpc.backend=direct (other solvers: "
                                 "mpc.backend=cvxpy)")
        import clarabel

        settings = clarabel.DefaultSettings()
        for name in solver_options:
            if not hasattr(settings, name):
                raise ParameterError(f"mpc.solver_options.{name}", solver_options[name],
                                     "a Clarabel setting (see clarabel.DefaultSettings)")
    return MPCSettings(
        horizon=check_range("mpc.horizon", _get(raw, "horizon", "mpc."), low=1, high=T,
                            integer=True),
        cost=cost,
        max_iter=check_range("mpc.max_iter", _get(raw, "max_iter", "mpc."), low=1,
                             integer=True),
        tol=number("tol", **positive),
        trust_radius=number("trust_radius", **positive),
        trust_shrink=number("trust_shrink", low=0.0, high=1.0, low_open=True),
        backend=backend,
        solver=solver,
        solver_options=solver_options,
    )


def build_system(cfg: SystemConfig) -> System:
    """The :class:`~pipeline.systems.System` a config describes."""
    return build_system_model(cfg.name, **cfg.params)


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
    """The system, its noise and the Lipschitz constant a run uses, with their sources."""

    system: System
    noise: NoiseModel
    noise_source: str
    L: float
    lipschitz_source: str
    #: ``bound=liu_metric``: the contraction metric (L is its L_M) and its tube.
    metric: Metric | None = None
    metric_tube: tubes.Tube | None = None


def build_model(cfg: RunConfig) -> Model:
    """Build the system and noise of ``cfg`` and resolve its ``lipschitz`` choice."""
    from pipeline import lipschitz

    system = build_system(cfg.system)
    noise, noise_source = build_noise(cfg.noise, cfg.system, system.n)
    if cfg.bound.name == METRIC_BOUND:
        # the metric replaces the `lipschitz` choice: its L_M is the constant the tube uses
        candidates = fit_metrics(system, cfg.system.lipschitz_low, cfg.system.lipschitz_high,
                                 cfg.bound.metric, seed=cfg.seed,
                                 cache_key={"name": cfg.system.name,
                                            "params": dict(cfg.system.params)})
        metric, tube = select_metric(candidates, lambda m: metric_tube(
            m, noise.sigma, system.n, cfg.T, cfg.delta, **cfg.bound.options()))
        source = (f"metric L_M (sampled max over {metric.samples} Jacobians, a lower bound on "
                  f"the supremum; cond(M) = {metric.condition:.3g})")
        return Model(system=system, noise=noise, noise_source=noise_source, L=metric.L,
                     lipschitz_source=source, metric=metric, metric_tube=tube)
    L, source = lipschitz.resolve(
        cfg.lipschitz, system,
        lambda: lipschitz.estimate(system, cfg.system.lipschitz_low, cfg.system.lipschitz_high,
                                   seed=cfg.seed),
    )
    return Model(system=system, noise=noise, noise_source=noise_source, L=L,
                 lipschitz_source=source)


def build_tube(cfg: RunConfig, model: Model) -> tubes.Tube:
    """The tube of ``cfg``'s bound at its δ and T for ``model``'s L, σ and dimension."""
    if cfg.bound.name == METRIC_BOUND:
        return model.metric_tube
    return tubes.compute(cfg.bound.name, L=model.L, sigma=model.noise.sigma, n=model.system.n,
                         T=cfg.T, delta=cfg.delta, **cfg.bound.options())
