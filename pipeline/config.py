"""The run schema: typed, documented settings, validated before any work starts.

Hydra composes ``conf/`` (:mod:`pipeline.compose`); :func:`parse` turns the composed
mapping into frozen dataclasses and checks every value, raising
:class:`~pipeline.errors.ParameterError` (one line: field, value, allowed range). Nothing here
runs anything: :mod:`pipeline.assemble` builds a run's objects from a :class:`RunConfig`.
Everything below the entry point takes these objects, never a ``DictConfig``, so the library
is usable from a notebook without Hydra.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from pipeline import bounds, region, synthesis, tubes
from pipeline.certify import CertificateSettings
from pipeline.errors import ParameterError, check_range, check_vector
from pipeline.mpc import ALL_BACKENDS, SCHEMES, CostSpec, MPCSettings
from pipeline.scenarios import Scenario, parse_scenario
from pipeline.systems import DeclaredSystem, System, from_config, is_declaration
from pipeline.systems.declared import RUN_KEYS

__all__ = [
    "SYSTEM_NAME",
    "BoundConfig",
    "NoiseConfig",
    "RunConfig",
    "SystemConfig",
    "TubesConfig",
    "check_system_name",
    "flatten",
    "load_plugins",
    "parse",
    "parse_system",
]

TASKS = ("tubes", "mpc", "min_width", "certify")
CONTROLLERS = ("mpc", "stabiliser")
#: The named ``lipschitz`` choices (besides a number).
LIPSCHITZ_CHOICES = ("paper", "estimated", "certified")
NOISE_READINGS = ("literal", "eta_squared")


@dataclass(frozen=True)
class SystemConfig:
    """Which system, with which parameters: a registered class, a user's ``_target_`` class
    or a declaration (states, inputs and expressions)."""

    #: The system's name (a registered class's: ``unicycle``, ``quadrotor``, ``linear``).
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
    #: Further boxes the Lipschitz report samples, ``(label, low, high)`` (e.g. one that
    #: holds a singularity, to show it).
    report_regions: tuple[tuple[str, tuple[float, ...], tuple[float, ...]], ...] = ()
    #: A declared system's declaration (:mod:`pipeline.systems.declared`), else None.
    declaration: Mapping[str, Any] | None = None
    #: A user's class (``_target_``, a dotted path to a System subclass), else None.
    target: str | None = None
    #: ``lipschitz_region: auto``: the L_M the grown region stops at (:mod:`pipeline.region`);
    #: None for a given region. :func:`parse` fills the region in.
    grow_to: float | None = None

    def cache_key(self) -> dict[str, Any]:
        """What identifies this system in caches: its name and parameters (and its
        declaration or class, if any)."""
        key: dict[str, Any] = {"name": self.name, "params": dict(self.params)}
        if self.declaration is not None:
            key["declaration"] = dict(self.declaration)
        if self.target is not None:
            key["target"] = self.target
        return key

    def build(self) -> System:
        """The :class:`~pipeline.systems.System` this describes."""
        return from_config(self.name, self.params, declaration=self.declaration,
                           target=self.target)


@dataclass(frozen=True)
class NoiseConfig:
    """The disturbance model."""

    #: ``gaussian`` or ``uniform``.
    kind: str
    #: The paper reading that sets the scale when no explicit value is given.
    reading: str
    #: Gaussian variance per coordinate, or a covariance matrix (overrides ``reading``).
    variance: float | tuple[tuple[float, ...], ...] | None
    #: Uniform half-width per coordinate (overrides ``reading``).
    half_width: float | None


@dataclass(frozen=True)
class BoundConfig:
    """The tube bound the controller erodes with (:mod:`pipeline.bounds`)."""

    #: Registered bound name.
    name: str
    #: The bound's validated options (e.g. ``liu``'s ``eps`` and ``dt``; ``liu_metric``'s
    #: ``metric`` settings); options left null are not listed.
    options: Mapping[str, Any] = field(default_factory=dict)

    def formula_options(self) -> dict[str, Any]:
        """The options that are keyword arguments of a tube formula (``eps``, ``dt``)."""
        return {k: v for k, v in self.options.items() if k in ("eps", "dt")}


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
class MinWidthConfig:
    """The narrowest-gap experiment (``experiment=min_width``): bisection per (bound, δ)."""

    #: Bounds to bisect for (registered names).
    bounds: tuple[str, ...]
    #: The δ values, from large to small.
    deltas: tuple[float, ...]
    #: The first bracket: a width expected infeasible and one expected feasible (checked;
    #: the upper end grows by half until ``max_high`` if it is not).
    low: float
    high: float
    max_high: float
    #: Bisection stops when the bracket is narrower than this.
    tol: float
    #: Parallel bisections.
    workers: int
    #: Where the result table is also written (None: only in the run directory).
    table: str | None


@dataclass(frozen=True)
class CertifyConfig:
    """The certificate task (``experiment=certify``)."""

    #: Also grow a box around the stabiliser's path until the certified L_M reaches
    #: ``target``, and report it (the region the task can live in).
    grow: bool = False
    #: The L_M a grown box stops at.
    target: float = 1.001


@dataclass(frozen=True)
class RunConfig:
    """A fully validated run."""

    task: str
    seed: int
    delta: float
    T: int
    #: ``paper``, ``estimated``, ``certified`` or a number >= 0.
    lipschitz: str | float
    system: SystemConfig
    noise: NoiseConfig
    bound: BoundConfig
    #: When ``lipschitz: certified`` stops refining its bound.
    certificate: CertificateSettings = field(default_factory=CertificateSettings)
    tubes: TubesConfig | None = field(default=None)
    #: The narrowest-gap experiment (task ``min_width``).
    min_width: MinWidthConfig | None = field(default=None)
    #: The certificate task (task ``certify``).
    certify: CertifyConfig | None = field(default=None)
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
    #: The Monte Carlo split into this many shards (jobs of a multirun, merged at its end).
    shards: int = 1
    #: Which shard this job runs (0 .. shards - 1).
    shard: int = 0

    # The task blocks a task needs (None in the others): each raises a one-line
    # ParameterError naming its field where the task has no such block.
    @property
    def closed_loop_scenario(self) -> Scenario:
        """The scenario of a closed-loop task (``mpc``, ``min_width``)."""
        return _required(self.scenario, "scenario", "a scenario for a closed-loop task")

    @property
    def mpc_settings(self) -> MPCSettings:
        """The controller settings of a closed-loop task."""
        return _required(self.mpc, "mpc", "controller settings for a closed-loop task")

    @property
    def tubes_settings(self) -> TubesConfig:
        """The ``tubes`` block of a tube comparison."""
        return _required(self.tubes, "tubes", "the tubes block of a tubes task")

    @property
    def min_width_settings(self) -> MinWidthConfig:
        """The ``min_width`` block of the narrowest-gap experiment."""
        return _required(self.min_width, "min_width", "the min_width block of its task")

    @property
    def shard_indices(self) -> range:
        """The trajectories of this job's shard (contiguous blocks; all of them if unsplit)."""
        n, k = self.n_trajectories, self.shards
        return range(self.shard * n // k, (self.shard + 1) * n // k)


_Block = TypeVar("_Block")


def _required(value: _Block | None, field_name: str, allowed: str) -> _Block:
    if value is None:
        raise ParameterError(field_name, None, allowed)
    return value


def _get(mapping: Mapping[str, Any], key: str, prefix: str) -> Any:
    if not isinstance(mapping, Mapping):
        raise ParameterError(prefix.rstrip("."), mapping, "a mapping")
    if key not in mapping:
        raise ParameterError(f"{prefix}{key}", None, "a value (missing)")
    return mapping[key]


def _vector(name: str, value: Any, length: int | None = None) -> tuple[float, ...]:
    return tuple(check_vector(name, value, length).tolist())


def _boolean(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ParameterError(name, value, "true or false")
    return value


def _optional(value: Any, check) -> Any:
    return None if value is None else check(value)


#: ``system.name``: it names the run's directory, so never a path and never a look-alike.
SYSTEM_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,63}")


def check_system_name(name: Any) -> str:
    """``name`` if it is a plain ASCII identifier (:data:`SYSTEM_NAME`).

    Raises
    ------
    ParameterError
        Naming ``system.name``.
    """
    if not isinstance(name, str) or not SYSTEM_NAME.fullmatch(name):
        raise ParameterError("system.name", str(name)[:80], "a plain ASCII identifier: a "
                             "letter, then letters, digits or _ (at most 64)")
    return name


def _region_target(box: Any) -> float | None:
    """``lipschitz_region: auto`` (target 1.001) or ``{auto: target}``: the L_M the grown
    region stops at; None for a box."""
    if box == "auto":
        return 1.001
    if isinstance(box, Mapping) and "auto" in box:
        if set(box) != {"auto"}:
            raise ParameterError("system.lipschitz_region", dict(box),
                                 "{low: [...], high: [...]}, 'auto' or {auto: target L_M}")
        return check_range("system.lipschitz_region.auto", box["auto"], low=0.0,
                           low_open=True)
    return None


#: Grown regions by (system, x0, T, target, κ, certificate settings, seed): a config is
#: parsed more than once in a run, and the growth certifies.
_GROWN: dict[str, region.GrownRegion] = {}


def _grown(system: SystemConfig, T: int, kappa: float,
           settings: CertificateSettings, seed: int) -> region.GrownRegion:
    """The grown region of ``system`` (once per process for one system and settings)."""
    assert system.grow_to is not None
    key = json.dumps([system.cache_key(), system.x0, T, system.grow_to, kappa,
                      dataclasses.asdict(settings), seed], sort_keys=True, default=str)
    if key not in _GROWN:
        _GROWN[key] = region.grow_region(system.build(), system.x0, T, system.grow_to, kappa,
                                         settings=settings, seed=seed)
    return _GROWN[key]


def _with_grown_region(system: SystemConfig, bound: BoundConfig, T: int,
                       seed: int) -> SystemConfig:
    """``system`` with its ``lipschitz_region: auto`` grown (:mod:`pipeline.region`)."""
    assert system.grow_to is not None
    allowed = "{low: [...], high: [...]}"
    if not isinstance(bounds.get(bound.name), bounds.CertifiedMetricBound) \
            or bound.options.get("box") is not None:
        raise ParameterError("system.lipschitz_region", "auto",
                             f"{allowed}: 'auto' grows the box on which a metric's L_M is "
                             f"certified, which bound=liu_certified or shaped_certified (with "
                             f"bound.box null) runs on; this run's bound is {bound.name}")
    kappa = float(max(bound.options["metric"].conditions))
    grown = _grown(system, T, kappa, bound.options["certificate"], seed)
    line = region.grown_line(grown, system.grow_to)
    synthesis.print_progress(line)
    if grown.low is None or grown.high is None:
        raise ParameterError("system.lipschitz_region", "auto", f"{allowed}: {line}")
    return dataclasses.replace(system, lipschitz_low=tuple(map(float, grown.low)),
                               lipschitz_high=tuple(map(float, grown.high)))


def parse_system(raw: Mapping[str, Any]) -> SystemConfig:
    """Validate the ``system`` block of a config (one file of ``conf/system``).

    The block names a registered class (``name``), a user's class (``_target_``, Hydra's
    convention, ``params`` its constructor's arguments) or declares the dynamics
    (``states``, ``inputs``, ``rate`` or ``next``, ...: :mod:`pipeline.systems.declared`).
    """
    name = _get(raw, "name", "system.")
    check_system_name(name)
    target = raw.get("_target_")
    declaration = None
    if target is not None and is_declaration(raw):
        raise ParameterError("system._target_", target, "absent in a declared system (rate "
                             "or next): a system is a class or a declaration, not both")
    if is_declaration(raw):
        # the dynamics' keys (and any unknown one, which the declaration refuses by name)
        declaration = {k: v for k, v in raw.items() if k == "name" or k not in RUN_KEYS}
        given = raw.get("params")
        # anything but a mapping is the declaration's to refuse, by its field
        params = dict(given) if isinstance(given, Mapping) else {}
    else:
        given = raw.get("params") if target is not None else _get(raw, "params", "system.")
        if given is not None and not isinstance(given, Mapping):
            raise ParameterError("system.params", str(given)[:80], "a mapping of the "
                                 "class's constructor arguments")
        params = dict(given or {})
    try:
        system = from_config(name, params, declaration=declaration, target=target)
    except ParameterError as exc:  # name a class's argument by its path in the config
        field = exc.field
        if declaration is None and field.startswith("system.") and not field.startswith(
                ("system.params", "system._target_")):
            field = field.replace("system.", "system.params.", 1)
        raise ParameterError(field, exc.value, exc.allowed) from None
    T = check_range("system.T", _get(raw, "T", "system."), low=1, integer=True)
    x0 = _vector("system.x0", _get(raw, "x0", "system."), system.n)
    if isinstance(system, DeclaredSystem):
        system.check_finite_at(np.asarray(x0))
    variances = _get(raw, "noise_variance", "system.")
    for reading in NOISE_READINGS:
        check_range(f"system.noise_variance.{reading}", _get(variances, reading,
                    "system.noise_variance."), low=0.0, low_open=True)
    box = _get(raw, "lipschitz_region", "system.")
    grow_to = _region_target(box)
    low: tuple[float, ...] = ()
    high: tuple[float, ...] = ()
    if grow_to is None:  # else found by parse(), which knows the bound and the horizon
        low = _vector("system.lipschitz_region.low",
                      _get(box, "low", "system.lipschitz_region."), system.n)
        high = _vector("system.lipschitz_region.high",
                       _get(box, "high", "system.lipschitz_region."), system.n)
        if any(lo > hi for lo, hi in zip(low, high, strict=True)):
            raise ParameterError("system.lipschitz_region", {"low": low, "high": high},
                                 "low <= high in every coordinate")
    extra = raw.get("report_regions") or []
    if isinstance(extra, str | bytes | Mapping) or not isinstance(extra, Sequence):
        raise ParameterError("system.report_regions", extra,
                             "a list of {label, low, high} boxes")
    regions = []
    for i, box in enumerate(extra):
        where = f"system.report_regions[{i}]."
        box_low = _vector(f"{where}low", _get(box, "low", where), system.n)
        box_high = _vector(f"{where}high", _get(box, "high", where), system.n)
        if any(lo > hi for lo, hi in zip(box_low, box_high, strict=True)):
            raise ParameterError(where.rstrip("."), {"low": box_low, "high": box_high},
                                 "low <= high in every coordinate")
        regions.append((str(_get(box, "label", where)), box_low, box_high))
    return SystemConfig(name=name, T=T, x0=x0, params=params,
                        noise_variance={k: float(variances[k]) for k in NOISE_READINGS},
                        lipschitz_low=low, lipschitz_high=high,
                        report_regions=tuple(regions), declaration=declaration,
                        target=target, grow_to=grow_to)


def _noise_variance(value: Any) -> float | tuple[tuple[float, ...], ...]:
    """A variance per coordinate (> 0), or a covariance matrix as a list of rows (its
    symmetry and definiteness are checked where n is known, by the noise model)."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        allowed = "a positive number, or a covariance matrix as a list of equal-length rows"
        rows = [row for row in value]
        if not rows or any(isinstance(r, str) or not isinstance(r, Sequence) for r in rows):
            raise ParameterError("noise.variance", list(value), allowed)
        matrix = [check_vector(f"noise.variance[{i}]", list(r), len(rows))
                  for i, r in enumerate(rows)]
        return tuple(tuple(float(v) for v in row) for row in matrix)
    return check_range("noise.variance", value, low=0.0, low_open=True)


def _parse_noise(raw: Mapping[str, Any]) -> NoiseConfig:
    kind = _get(raw, "kind", "noise.")
    if kind not in ("gaussian", "uniform"):
        raise ParameterError("noise.kind", kind, "one of gaussian, uniform")
    reading = raw.get("reading", "eta_squared")
    if reading not in NOISE_READINGS:
        raise ParameterError("noise.reading", reading, f"one of {', '.join(NOISE_READINGS)}")
    positive: dict[str, Any] = {"low": 0.0, "low_open": True}
    variance = _optional(raw.get("variance"), _noise_variance)
    half_width = _optional(raw.get("half_width"), lambda v: check_range("noise.half_width", v,
                                                                        **positive))
    return NoiseConfig(kind=kind, reading=reading, variance=variance, half_width=half_width)


def _parse_bound(raw: Mapping[str, Any], T: int) -> BoundConfig:
    name = _get(raw, "name", "bound.")
    bound = bounds.get(name)  # raises naming the registered bounds
    return BoundConfig(name=name, options=bound.parse_options(raw, T))


def _parse_tubes(raw: Mapping[str, Any]) -> TubesConfig:
    compare = _get(raw, "compare", "tubes.")
    if isinstance(compare, str) or not isinstance(compare, Sequence) or not compare:
        raise ParameterError("tubes.compare", compare, "a non-empty list of bound names")
    for name in compare:
        if name not in tubes.available():
            # a bound with its own norm (a metric's, shaped, prs) is a row as the run's own
            raise ParameterError("tubes.compare", name, f"one of {', '.join(tubes.available())}"
                                 f" (a bound with a norm of its own is compared as the run's: "
                                 f"bound={name} adds its row, every other row in its norm)")
    unit: dict[str, Any] = {"low": 0.0, "high": 1.0, "low_open": True, "high_open": True}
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


def load_plugins(names: Any) -> tuple[str, ...]:
    """Import the user's modules a config lists under ``plugins`` (they register bounds with
    :func:`pipeline.tubes.register` or :func:`pipeline.bounds.register` when imported).

    Raises
    ------
    ParameterError
        For a list that is not one of module names, or a module that does not import.
    """
    names = names or []
    if isinstance(names, str) or not isinstance(names, Sequence):
        raise ParameterError("plugins", names, "a list of importable module names")
    for i, name in enumerate(names):
        if not isinstance(name, str) or not all(p.isidentifier() for p in name.split(".")):
            raise ParameterError(f"plugins[{i}]", name, "a dotted module name (my_pkg.bounds)")
        try:
            importlib.import_module(name)
        except (ImportError, SyntaxError) as error:
            raise ParameterError(f"plugins[{i}]", name,
                                 f"an importable module ({type(error).__name__}: {error})"
                                 ) from None
    return tuple(names)


def parse(raw: Mapping[str, Any]) -> RunConfig:
    """Validate a composed config (plain mapping, e.g. ``OmegaConf.to_container``).

    The modules under ``plugins`` are imported first, so that the bounds they register are
    known when the bound is validated.

    Raises
    ------
    ParameterError
        On the first invalid value, naming the field, the value and what is allowed.
    """
    load_plugins(raw.get("plugins"))
    # a scenario means the closed loop, unless an experiment names the task
    task = raw.get("task") or ("mpc" if raw.get("scenario") else "tubes")
    if task not in TASKS:
        raise ParameterError("task", task, f"one of {', '.join(TASKS)}")
    seed = check_range("seed", _get(raw, "seed", ""), low=0, integer=True)
    delta = check_range("delta", _get(raw, "delta", ""), low=0.0, high=1.0, low_open=True,
                        high_open=True)
    T = check_range("T", _get(raw, "T", ""), low=1, integer=True)
    lipschitz = _get(raw, "lipschitz", "")
    if not (lipschitz in LIPSCHITZ_CHOICES or (
            isinstance(lipschitz, int | float) and not isinstance(lipschitz, bool))):
        raise ParameterError("lipschitz", lipschitz,
                             "'paper', 'estimated', 'certified' or a number >= 0")
    certificate = CertificateSettings.parse(raw.get("certificate"), "certificate")
    if not isinstance(lipschitz, str):
        lipschitz = check_range("lipschitz", lipschitz, low=0.0)
    system = parse_system(_get(raw, "system", ""))
    noise = _parse_noise(_get(raw, "noise", ""))
    bound = _parse_bound(_get(raw, "bound", ""), T)
    if system.grow_to is not None:
        system = _with_grown_region(system, bound, T, seed)
    tubes_cfg = _parse_tubes(_get(raw, "tubes", "")) if task == "tubes" else None
    scenario = mpc = None
    noisy = True
    min_width = _parse_min_width(_get(raw, "min_width", "")) if task == "min_width" else None
    certify_cfg = _parse_certify(raw.get("certify") or {}) if task == "certify" else None
    if task in ("mpc", "min_width"):
        scenario = parse_scenario(_get(raw, "scenario", ""), system.build())
        mpc = _parse_mpc(_get(raw, "mpc", ""), len(system.x0), T)
        if bound.options.get("rows") and scenario.obstacles:
            raise ParameterError("bound.rows", True, "false with obstacles (the rows' union "
                                 "covers the path constraints only; obstacles need the "
                                 "whole ellipsoid)")
        sim = _get(raw, "sim", "")
        noisy = sim.get("noise", True)
        if not isinstance(noisy, bool):
            raise ParameterError("sim.noise", noisy, "true or false")
        controller = sim.get("controller", "mpc")
        if controller not in CONTROLLERS:
            raise ParameterError("sim.controller", controller,
                                 f"one of {', '.join(CONTROLLERS)}")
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
        extra["shards"] = check_range("sim.shards", sim.get("shards", 1), low=1,
                                      high=extra["n_trajectories"], integer=True)
        extra["shard"] = check_range("sim.shard", sim.get("shard", 0), low=0,
                                     high=extra["shards"] - 1, integer=True)
        if not isinstance(extra["record_setup_errors"], bool):
            raise ParameterError("sim.record_setup_errors", extra["record_setup_errors"],
                                 "true or false")
    else:
        extra = {}
    return RunConfig(task=task, seed=seed, delta=delta, T=T, lipschitz=lipschitz, system=system,
                     certificate=certificate, noise=noise, bound=bound, tubes=tubes_cfg,
                     min_width=min_width, certify=certify_cfg, scenario=scenario, mpc=mpc,
                     noisy=noisy, **extra)


def _parse_certify(raw: Mapping[str, Any]) -> CertifyConfig:
    if not isinstance(raw, Mapping) or set(raw) - {"grow", "target"}:
        raise ParameterError("certify", raw, "{grow: true or false, target: L_M > 0}")
    grow = raw.get("grow", False)
    if not isinstance(grow, bool):
        raise ParameterError("certify.grow", grow, "true or false")
    return CertifyConfig(grow=grow, target=check_range("certify.target",
                                                       raw.get("target", 1.001), low=0.0,
                                                       low_open=True))


def _parse_min_width(raw: Mapping[str, Any]) -> MinWidthConfig:
    names = _get(raw, "bounds", "min_width.")
    if isinstance(names, str) or not isinstance(names, Sequence) or not names:
        raise ParameterError("min_width.bounds", names, "a non-empty list of bounds")
    for name in names:
        bounds.get(name)
    deltas = _get(raw, "deltas", "min_width.")
    if isinstance(deltas, str) or not isinstance(deltas, Sequence) or not deltas:
        raise ParameterError("min_width.deltas", deltas, "a non-empty list of δ in (0, 1)")
    deltas = [check_range("min_width.deltas", d, low=0.0, high=1.0, low_open=True,
                          high_open=True) for d in deltas]
    low = check_range("min_width.low", _get(raw, "low", "min_width."), low=0.0, low_open=True)
    high = check_range("min_width.high", _get(raw, "high", "min_width."), low=low,
                       low_open=True)
    max_high = check_range("min_width.max_high", _get(raw, "max_high", "min_width."),
                           low=high)
    table = raw.get("table")
    if table is not None and not isinstance(table, str):
        raise ParameterError("min_width.table", table, "a file path or null")
    return MinWidthConfig(
        bounds=tuple(names), deltas=tuple(sorted(deltas, reverse=True)), low=low, high=high,
        max_high=max_high,
        tol=check_range("min_width.tol", _get(raw, "tol", "min_width."), low=0.0,
                        low_open=True),
        workers=check_range("min_width.workers", raw.get("workers", 1), low=1, integer=True),
        table=table)


def _parse_mpc(raw: Mapping[str, Any], n: int, T: int) -> MPCSettings:
    import cvxpy

    def number(key: str, **limits) -> float:
        return check_range(f"mpc.{key}", _get(raw, key, "mpc."), **limits)

    positive: dict[str, Any] = {"low": 0.0, "low_open": True}
    known = {f.name for f in dataclasses.fields(MPCSettings)}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise ParameterError(f"mpc.{unknown[0]}", raw[unknown[0]],
                             f"an MPC setting (one of {', '.join(sorted(known))})")
    cost_raw = _get(raw, "cost", "mpc.")
    kind = _get(cost_raw, "kind", "mpc.cost.")
    if kind == "l1":
        state_weights: tuple[float, ...] = ()
        if cost_raw.get("state_weights") is not None:
            state_weights = _vector("mpc.cost.state_weights", cost_raw["state_weights"], n)
            if any(v < 0 for v in state_weights):
                raise ParameterError("mpc.cost.state_weights", list(state_weights),
                                     "non-negative weights, one per state coordinate")
        cost = CostSpec("l1", a=check_range("mpc.cost.a", _get(cost_raw, "a", "mpc.cost."),
                                            low=0.0),
                        b=check_range("mpc.cost.b", _get(cost_raw, "b", "mpc.cost."), low=0.0),
                        state_weights=tuple(state_weights))
    elif kind == "quadratic":
        weights: dict[str, Any] = {}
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
    default = MPCSettings()
    scheme = raw.get("scheme", default.scheme)
    if scheme not in SCHEMES:
        raise ParameterError("mpc.scheme", scheme, f"one of {', '.join(SCHEMES)}")
    backend = raw.get("backend", "direct")
    if backend not in ALL_BACKENDS:
        raise ParameterError("mpc.backend", backend, f"one of {', '.join(ALL_BACKENDS)}")
    if backend == "acados":
        from pipeline.mpc import acados

        if scheme != "rti":
            raise ParameterError("mpc.scheme", scheme, "rti with mpc.backend=acados (one "
                                 "SQP-RTI iteration per step)")
        if not acados.available():
            raise ParameterError("mpc.backend", backend, f"direct, cvxpy or daqp (acados is "
                                 f"not unpacked in {acados.ACADOS_ROOT}: make bench)")
    solver_options = dict(raw.get("solver_options") or {})
    if backend == "daqp" and cost.kind != "quadratic":
        raise ParameterError("mpc.backend", backend, "direct or cvxpy for an L1 cost (daqp "
                             "solves the condensed QP of a quadratic cost)")
    if backend in ("direct", "daqp", "acados"):
        if solver != "CLARABEL":
            raise ParameterError("mpc.solver", solver,
                                 f"CLARABEL with mpc.backend={backend} (other solvers: "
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
        scheme=scheme,
        rti_backoff=check_range("mpc.rti_backoff", raw.get("rti_backoff", default.rti_backoff),
                                low=0.0),
        rti_retry_shrink=check_range("mpc.rti_retry_shrink",
                                     raw.get("rti_retry_shrink", default.rti_retry_shrink),
                                     low=0.0, high=1.0, low_open=True),
        rti_retries=check_range("mpc.rti_retries", raw.get("rti_retries", default.rti_retries),
                                low=0, integer=True),
        reuse_first_step=_boolean("mpc.reuse_first_step",
                                  raw.get("reuse_first_step", default.reuse_first_step)),
        first_plan_only=_boolean("mpc.first_plan_only",
                                 raw.get("first_plan_only", default.first_plan_only)),
        acados_damping=check_range("mpc.acados_damping",
                                   raw.get("acados_damping", default.acados_damping), low=0.0),
        acados_qp_tol=None if raw.get("acados_qp_tol", default.acados_qp_tol) is None else
        check_range("mpc.acados_qp_tol", raw.get("acados_qp_tol", default.acados_qp_tol),
                    low=0.0, high=1.0, low_open=True),
        acados_qp_iter_max=None if raw.get("acados_qp_iter_max",
                                           default.acados_qp_iter_max) is None else
        check_range("mpc.acados_qp_iter_max",
                    raw.get("acados_qp_iter_max", default.acados_qp_iter_max), low=1,
                    integer=True),
        objective_tol=check_range("mpc.objective_tol",
                                  raw.get("objective_tol", default.objective_tol), **positive),
        check_tol=check_range("mpc.check_tol", raw.get("check_tol", default.check_tol),
                              low=0.0),
        phase1_penalty=check_range("mpc.phase1_penalty",
                                   raw.get("phase1_penalty", default.phase1_penalty),
                                   **positive),
        phase1_max_iter=check_range("mpc.phase1_max_iter",
                                    raw.get("phase1_max_iter", default.phase1_max_iter), low=1,
                                    integer=True),
        solver=solver,
        solver_options=solver_options,
    )


def flatten(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested mapping as one level of dotted keys (``{"a": {"b": 1}}`` -> ``{"a.b": 1}``)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping) and value:
            flat.update(flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat
