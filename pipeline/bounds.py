"""The bounds a run can erode with, by name: each parses its own options and resolves itself.

A run names one bound (``bound=liu``). Resolving it against a system gives the tube the MPC
erodes with and the Lipschitz constant that tube used (:class:`ResolvedBound`):

- every radius formula of :mod:`pipeline.tubes` (``liu``, ``kohler``, ...) is a
  :class:`FormulaBound`: L comes from the run's ``lipschitz`` choice
  (:func:`pipeline.lipschitz.resolve`) and the options are the formula's keyword arguments;
- ``liu_metric`` is a :class:`MetricBound`: it fits contraction metrics
  (:mod:`pipeline.metric`) over the system's region, keeps the one that erodes the positions
  least at the run's δ, and its L is that metric's L_M (the ``lipschitz`` choice is ignored);
- ``liu_certified`` is a :class:`CertifiedMetricBound`: the same fits on a box, each metric's
  L_M certified over the whole box and every input (:mod:`pipeline.certify`, or the
  quadrotor's own derivation), and the tube carries the box as the region the MPC keeps the
  nominal in; ``shaped_certified`` is the same certificate carrying the shaped tube;
- ``shaped`` is a :class:`ShapedBound`: ellipsoids from a matrix supermartingale with the
  noise's whole covariance (:mod:`pipeline.shaped`), from the one Jacobian of a system affine
  in x, else in a fitted metric as ``liu_metric``'s;
- ``prs`` and ``prs_union`` are :class:`PRSBound` s: the covariance-propagated reachable
  sets of the peers' stochastic MPC (:mod:`pipeline.prs`), per time and for all t; sound
  only for linear dynamics with Gaussian noise (``guaranteed`` says whether the run's are).

Adding a bound means registering one more :class:`Bound` here (or a formula in
:mod:`pipeline.tubes`); nothing elsewhere tests a bound's name.
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, cast

import numpy as np

from pipeline import certify, lipschitz, prs, shaped, synthesis, tubes
from pipeline.errors import ParameterError, check_range
from pipeline.lipschitz import LipschitzEstimate
from pipeline.metric import (
    Metric,
    MetricCache,
    MetricSettings,
    fit_metrics,
    metric_tube,
    select_metric,
)
from pipeline.provenance import code_version
from pipeline.systems import ErrorModel, System
from pipeline.systems.linear import Linear

__all__ = ["Bound", "BoundRequest", "CertifiedMetricBound", "FormulaBound", "MetricBound",
           "PRSBound", "ResolvedBound", "ShapedBound", "available",
           "get", "parse_metric_settings", "register"]


@dataclass(frozen=True)
class BoundRequest:
    """What resolving a bound may need to know about a run.

    Attributes
    ----------
    system : System
    sigma : float
        Sub-Gaussian parameter of the noise.
    T : int
        Horizon.
    delta : float
        Failure probability.
    lipschitz : str or float
        The run's ``lipschitz`` choice (``paper``, ``estimated``, ``certified`` or a number).
    region : (low, high)
        The state box Lipschitz constants and metrics are sampled over.
    seed : int
        Seeds every sample.
    system_key : dict
        What identifies the system beyond its name (its config), for caches.
    metric_cache : MetricCache or None
        Where fitted metrics are kept between runs.
    certificate : CertificateSettings
        When ``lipschitz: certified`` stops refining its bound.
    covariance : (n, n) array or None
        The noise covariance if the noise is Gaussian.
    """

    system: System
    sigma: float
    T: int
    delta: float
    lipschitz: str | float
    region: tuple[Sequence[float], Sequence[float]]
    seed: int
    system_key: Mapping[str, Any] = field(default_factory=dict)
    metric_cache: MetricCache | None = None
    certificate: certify.CertificateSettings = field(
        default_factory=certify.CertificateSettings)
    #: The noise's covariance when it is Gaussian (None: another noise), for ``prs``.
    covariance: np.ndarray | None = None

    def estimate_lipschitz(self) -> LipschitzEstimate:
        """The sampled Lipschitz estimate over the region."""
        low, high = self.region
        return lipschitz.estimate(self.system, low, high, seed=self.seed,
                                  field="system.lipschitz_region")


@dataclass(frozen=True)
class ResolvedBound:
    """A bound resolved for one run."""

    tube: tubes.Tube
    #: The Lipschitz constant the tube used.
    L: float
    #: Where L came from, in words.
    lipschitz_source: str
    #: The contraction metric whose norm the tube is measured in (None: Euclidean).
    metric: Metric | None = None


class Bound(Protocol):
    """A bound a run can erode with."""

    @property
    def name(self) -> str:
        """The name a config selects it by (``bound.name``)."""

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """Validate the config block ``bound`` (all keys but ``name``) into options."""

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """The tube and the L of this bound for the run described by ``request``."""


#: Checks of the formulas' options, by keyword (the value is never None here).
_OPTION_CHECKS: dict[str, Callable[[Any, int], Any]] = {
    "eps": lambda v, T: check_range("bound.eps", v, low=0.0, high=1.0, low_open=True,
                                    high_open=True),
    "dt": lambda v, T: check_range("bound.dt", v, low=1, high=T, integer=True),
}


def _formula_options(name: str) -> tuple[str, ...]:
    """The options a formula of :mod:`pipeline.tubes` takes that a config can set."""
    parameters = inspect.signature(tubes.formula(name)).parameters
    return tuple(key for key in parameters if key in _OPTION_CHECKS)


def _parse_formula_options(name: str, raw: Mapping[str, Any], T: int,
                           extra: Sequence[str] = ()) -> dict[str, Any]:
    """Validated options of formula ``name``: null means 'the formula's default'."""
    accepted = _formula_options(name)
    options = {}
    for key, value in raw.items():
        if key == "name" or key in extra or value is None:
            continue
        if key not in accepted:
            raise ParameterError(f"bound.{key}", value,
                                 f"null (the {name} bound takes "
                                 f"{', '.join(accepted) or 'no options'})")
        options[key] = _OPTION_CHECKS[key](value, T)
    return options


@dataclass(frozen=True)
class FormulaBound:
    """A radius formula of :mod:`pipeline.tubes`, with L from the run's ``lipschitz`` choice."""

    name: str

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """The formula's options (``eps``, ``dt`` for ``liu``); others must be null."""
        return _parse_formula_options(self.name, raw, T)

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """L from the ``lipschitz`` choice, then the formula's tube.

        A system with exact error dynamics (:meth:`~pipeline.systems.System.error_model`)
        brings its own L, noise and dimension: the formula bounds the centred part of its
        tracked error and the drift of the noise's conditional mean is added.
        """
        model = request.system.error_model(request.sigma)
        if model is not None:
            return self._resolve_exact(request, options, model)
        if request.lipschitz == "certified":
            return self._resolve_certified(request, options)
        L, source = lipschitz.resolve(request.lipschitz, request.system,
                                      request.estimate_lipschitz)
        tube = tubes.compute(self.name, L=L, sigma=request.sigma, n=request.system.n,
                             T=request.T, delta=request.delta, **options)
        return ResolvedBound(tube=tube, L=L, lipschitz_source=source)

    def _resolve_certified(self, request: BoundRequest, options: Mapping[str, Any]
                           ) -> ResolvedBound:
        """L certified on the system's Lipschitz region; the tube carries that region, so
        the MPC keeps the nominal in it shrunk by the tube and the actual state stays where
        L holds."""
        system = request.system
        low, high = request.region
        certificate = certify.certify_system(system, low, high, field="system.lipschitz_region",
                                             settings=request.certificate)
        tube = tubes.compute(self.name, L=certificate.L, sigma=request.sigma, n=system.n,
                             T=request.T, delta=request.delta, **options)
        params = {**tube.params, **_certificate_params(certificate)}
        tube = dataclasses.replace(tube, params=params,
                                   region=certify.certified_region(system, low, high))
        return ResolvedBound(tube=tube, L=certificate.L,
                             lipschitz_source=f"certified on the Lipschitz region: "
                                              f"{certificate.summary()}")

    def _resolve_exact(self, request: BoundRequest, options: Mapping[str, Any],
                       model: ErrorModel) -> ResolvedBound:
        if request.lipschitz != "paper":
            raise ParameterError("lipschitz", request.lipschitz,
                                 f"'paper' ({request.system.name}'s L is exact: "
                                 f"{model.source})")
        if tubes.needs_samples(self.name):
            raise ParameterError("bound", self.name, f"an analytic bound for "
                                 f"{request.system.name} (liu, kohler, kohler_union)")
        centred = tubes.compute(self.name, L=model.L, sigma=model.sigma, n=model.n,
                                T=request.T, delta=request.delta, **options)
        tube = tubes.with_bias(centred, L=model.L, bias=model.bias,
                               coordinates=model.coordinates, margin=model.margin)
        return ResolvedBound(tube=tube, L=model.L, lipschitz_source=model.source)


def _certificate_params(certificate: certify.Certificate) -> dict[str, Any]:
    """What a tube records of the certificate behind its L."""
    return {"certified": True, "certificate_sampled": certificate.sampled,
            "certificate_boxes": certificate.boxes,
            "certificate_converged": certificate.converged,
            # the (x, u) sub-box where the bound is largest
            "certificate_worst": (certificate.worst_low[0].tolist(),
                                  certificate.worst_high[0].tolist())}


def parse_metric_settings(raw: Mapping[str, Any]) -> MetricSettings:
    """Validate ``bound.metric`` (defaults for missing keys) into :class:`MetricSettings`."""
    if not isinstance(raw, Mapping):
        raise ParameterError("bound.metric", raw, "a mapping of metric settings")
    unknown = sorted(set(raw) - {f.name for f in dataclasses.fields(MetricSettings)})
    if unknown:
        raise ParameterError(f"bound.metric.{unknown[0]}", raw[unknown[0]],
                             "one of the keys states, check_states, conditions, tol, rounds, "
                             "added, cache")
    default = MetricSettings()
    count: dict[str, Any] = {"low": 1, "integer": True}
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


@dataclass(frozen=True)
class MetricBound:
    """The ``liu`` tube in the norm of a fitted contraction metric (:mod:`pipeline.metric`)."""

    name: str = "liu_metric"

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """``liu``'s options plus ``metric`` (:class:`MetricSettings`)."""
        options = _parse_formula_options("liu", raw, T, extra=("metric",))
        options["metric"] = parse_metric_settings(raw.get("metric") or {})
        return options

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """Fit (or load) the metrics, keep the least-eroding one at δ; L is its L_M."""
        if request.system.error_model(request.sigma) is not None:
            raise ParameterError("bound", self.name, f"liu, kohler or kohler_union "
                                 f"({request.system.name}'s error dynamics are exact)")
        liu_options = {k: v for k, v in options.items() if k != "metric"}
        candidates = _region_metrics(request, options)
        metric, tube = select_metric(candidates, lambda m: metric_tube(
            m, request.sigma, request.system.n, request.T, request.delta, **liu_options))
        source = (f"metric L_M (sampled max over {metric.samples} Jacobians, a lower bound on "
                  f"the supremum; cond(M) = {metric.condition:.3g})")
        return ResolvedBound(tube=tube, L=metric.L, lipschitz_source=source, metric=metric)


def _region_metrics(request: BoundRequest, options: Mapping[str, Any]) -> list[Metric]:
    """The contraction metrics fitted (or loaded) over the run's region with the options'
    ``metric`` settings: the candidates of ``liu_metric`` and ``shaped``."""
    low, high = request.region
    return fit_metrics(request.system, low, high, options.get("metric") or MetricSettings(),
                       seed=request.seed, cache=request.metric_cache,
                       cache_key=dict(request.system_key))


def _parse_box(raw: Any, n: int) -> tuple[tuple[float | None, ...], tuple[float | None, ...]]:
    """``bound.box``: ``{low: [...], high: [...]}`` with n entries each, null = unbounded."""
    if not isinstance(raw, Mapping) or set(raw) != {"low", "high"}:
        raise ParameterError("bound.box", raw, "{low: [...], high: [...]} (null: unbounded)")
    sides = []
    for side in ("low", "high"):
        values = raw[side]
        if (not isinstance(values, Sequence) or isinstance(values, str) or len(values) != n
                or any(v is not None and (isinstance(v, bool) or not isinstance(v, int | float))
                       for v in values)):
            raise ParameterError(f"bound.box.{side}", values, f"{n} numbers or nulls")
        sides.append(tuple(None if v is None else float(v) for v in values))
    low, high = sides
    for i, (a, b) in enumerate(zip(low, high, strict=True)):
        if a is not None and b is not None and not a < b:
            raise ParameterError("bound.box", {"low": list(low), "high": list(high)},
                                 f"low < high in every bounded coordinate (not at {i})")
    return low, high


@dataclass(frozen=True)
class CertifiedMetricBound:
    """``liu_metric`` on a box where each candidate metric's contraction is certified.

    The metrics are fitted on Jacobians where the contraction is hardest on the box
    (``bound.box``); each candidate's L is then a certified supremum over the whole box and
    all of U, not a sampled maximum:

    - for a declared system, by the generic certificate (:mod:`pipeline.certify`: vertex
      enumeration where the Jacobian is affine, branch and bound on interval enclosures
      elsewhere, until within ``bound.tol`` of the sampled value or ``bound.budget``
      sub-boxes), each metric synthesised against its own certificate
      (:func:`pipeline.synthesis.certified_metric`: fit, certify, cut with the certificate's
      worst vertex matrices, refit) from the Euclidean certificate's worst members, and the
      result stored under a key of everything it depends on;
    - for a hand-written class with ``certify_contraction`` (the quadrotor), by its own
      derivation (a vertex grid plus a Lipschitz margin, ``bound.grid``), fitted on its
      vertices at ``bound.fit_spacing``.

    The tube carries the box as its region: the MPC keeps the nominal inside the box shrunk
    by the tube's shadow, so the actual state stays where L holds (f extends off the box
    with the same L, Kirszbraun, so the tube argument is unchanged).

    With ``shaped`` (``bound=shaped_certified``) the same certified metric and L_M carry the
    shaped tube of :func:`pipeline.shaped.metric_tube` instead (the noise's whole covariance,
    a matrix supermartingale; the Liu tube kept where it is smaller). Its premise is the
    Liu tube's, ``‖M^½ J M^{-½}‖ <= L_M`` for every Jacobian on the box, which the
    certificate proves; the metric, the certificate and its store are the same.
    """

    shaped: bool = False

    @property
    def name(self) -> str:
        """``shaped_certified`` with the shaped tube, else ``liu_certified``."""
        return "shaped_certified" if self.shaped else "liu_certified"

    _OWN = ("metric", "box", "grid", "fit_spacing", "tol", "budget", "refits", "second_order")

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """``liu``'s options, ``metric`` settings, ``box`` (null: the Lipschitz region);
        ``tol``, ``budget`` and ``refits`` (the generic certificate); ``grid`` and
        ``fit_spacing`` (a hand-written certificate's θ spacings of its grid and of the
        vertices the metric is fitted on)."""
        options = _parse_formula_options("liu", raw, T, extra=self._OWN)
        options["metric"] = parse_metric_settings(raw.get("metric") or {})
        options["box"] = raw.get("box")
        options["grid"] = check_range("bound.grid", raw.get("grid", 1e-3), low=0.0,
                                      low_open=True)
        options["fit_spacing"] = check_range("bound.fit_spacing", raw.get("fit_spacing", 0.1),
                                             low=0.0, low_open=True)
        options["refits"] = check_range("bound.refits", raw.get("refits", 4), low=0,
                                        integer=True)
        options["certificate"] = certify.CertificateSettings.parse(
            {k: raw[k] for k in ("tol", "budget", "second_order") if raw.get(k) is not None},
            "bound")
        return options

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """Fit on the box, certify every candidate, keep the least-eroding one at δ."""
        system = request.system
        hand_written = hasattr(system, "certify_contraction")
        if not (hand_written or certify.supports(system)):
            raise ParameterError("bound", self.name, f"a bound {system.name} supports "
                                 "(liu_certified needs a declared system, or a class that "
                                 "certifies a metric on a box: the quadrotor)")
        low: tuple[float | None, ...]
        high: tuple[float | None, ...]
        if options["box"] is None:
            # the box the run's Lipschitz constant is sampled over
            low, high = (tuple(float(v) for v in side) for side in request.region)
        else:
            low, high = _parse_box(options["box"], system.n)
        liu_options = {k: v for k, v in options.items()
                       if k not in (*self._OWN, "certificate")}
        settings = options.get("metric") or MetricSettings()
        # the Jacobian does not depend on the unbounded coordinates (else: refused below)
        fit_low = [0.0 if v is None else v for v in low]
        fit_high = [0.0 if v is None else v for v in high]

        def fitted(fit: np.ndarray, conditions: Sequence[float] = settings.conditions
                   ) -> list[Metric]:
            return fit_metrics(system, fit_low, fit_high,
                               dataclasses.replace(settings, conditions=tuple(conditions)),
                               seed=request.seed,
                               cache=request.metric_cache,
                               cache_key={**dict(request.system_key), "certified": True},
                               fit_jacobians=fit)

        stored: list[Metric] | None = None
        if hand_written:
            # the hand-derived quadrotor's own certificate (hand_written: it has these methods)
            states, _ = cast(Any, system).certificate_states(low, high, options["fit_spacing"])
            certified = [self._hand_certified(system, metric, low, high, options["grid"])
                         for metric in fitted(system.jac_x(states, np.zeros(system.p)))]
        else:
            key = self._cache_key(request, low, high, options)
            stored = (None if request.metric_cache is None or key is None
                      else request.metric_cache.load(key))
            if stored is not None:
                # a certificate is a deterministic function of the key (the tapes, the box,
                # the settings and the code that computes it): re-used, and said so
                certified = [(m, {"certified": True, "certificate_cached": True},
                              f"certified on the box (the stored certificate {key}); "
                              f"cond(M) = {m.condition:.3g}") for m in stored]
            else:
                certified = self._generic_certified(system, low, high, options)
        details = {id(m): (p, source) for m, p, source in certified}
        region = (np.array([-np.inf if v is None else v for v in low]),
                  np.array([np.inf if v is None else v for v in high]))
        if not hand_written:
            region = certify.certified_region(system, low, high)

        noise = (np.asarray(request.covariance, dtype=float) if request.covariance is not None
                 else request.sigma**2 * np.eye(system.n))

        def tube_of(metric: Metric) -> tubes.Tube:
            tube = (shaped.metric_tube(metric.M, metric.L, noise, request.T, request.delta,
                                       liu_options=liu_options,
                                       params={"condition": metric.condition})
                    if self.shaped else
                    metric_tube(metric, request.sigma, system.n, request.T, request.delta,
                                **liu_options))
            params = {**tube.params, **details[id(metric)][0]}
            return dataclasses.replace(tube, name=self.name, params=params, region=region)

        metric, tube = select_metric([m for m, _, _ in certified], tube_of)
        if not hand_written and stored is None:
            # the rounds certify on a part of the budget; the chosen metric gets all of it
            final = self._final_certificate(system, low, high, options["certificate"],
                                            metric, details)
            if request.metric_cache is not None and key is not None:
                request.metric_cache.store(key, [final if m is metric else m
                                                 for m, _, _ in certified])
            metric, tube = final, tube_of(final)
        return ResolvedBound(tube=tube, L=metric.L, lipschitz_source=details[id(metric)][1],
                             metric=metric)

    @staticmethod
    def _cache_key(request: BoundRequest, low: Sequence[float | None],
                   high: Sequence[float | None], options: Mapping[str, Any]) -> str | None:
        """What identifies a synthesised certificate (None: no system key to cache under)."""
        if not request.system_key:
            return None
        described = {"system": request.system.name, "key": dict(request.system_key),
                     "low": list(low), "high": list(high),
                     "certificate": dataclasses.asdict(options["certificate"]),
                     "metric": dataclasses.asdict(options["metric"]),
                     "refits": options["refits"], "kind": "synthesised certificate",
                     "code": code_version("certify", "synthesis.py", "metric.py", "shaped.py",
                                          "systems")}
        return hashlib.sha256(json.dumps(described, sort_keys=True, default=str)
                              .encode()).hexdigest()[:16]

    @staticmethod
    def _final_certificate(system: System, low: Sequence[float | None],
                           high: Sequence[float | None], settings: certify.CertificateSettings,
                           metric: Metric, details: dict[int, tuple[dict[str, Any], str]]
                           ) -> Metric:
        """``metric`` with its L_M re-certified on the full budget (the smaller of the two
        certified bounds: both hold)."""
        final = certify.certify_system(system, low, high, field="bound.box", settings=settings,
                                       factor=shaped.symmetric_root(metric.M))
        synthesis.print_progress(f"  chosen metric (cond(M) = {metric.condition:.3g}), on the "
                                 f"full budget: {final.summary()}")
        params = details[id(metric)][0]
        if final.L >= metric.L:
            return metric
        better = dataclasses.replace(metric, L=final.L)
        details[id(better)] = ({**params, **_certificate_params(final)},
                               f"certified on the box: {final.summary()}; "
                               f"cond(M) = {metric.condition:.3g}")
        return better

    @staticmethod
    def _hand_certified(system: System, metric: Metric, low: Sequence[float | None],
                        high: Sequence[float | None], grid: float
                        ) -> tuple[Metric, dict[str, Any], str]:
        result = cast(Any, system).certify_contraction(metric.M, low, high, grid)
        params = {"certified": True, "certificate_grid_max": result["grid_max"],
                  "certificate_margin": result["margin"],
                  "certificate_jacobians": result["jacobians"]}
        source = (f"certified on the box (grid max {result['grid_max']:.6g} over "
                  f"{int(result['jacobians'])} Jacobians + margin {result['margin']:.2g}; "
                  f"cond(M) = {metric.condition:.3g})")
        return dataclasses.replace(metric, L=result["L"]), params, source

    @staticmethod
    def _generic_certified(system: System, low: Sequence[float | None],
                           high: Sequence[float | None], options: Mapping[str, Any]
                           ) -> list[tuple[Metric, dict[str, Any], str]]:
        """Per cap κ: a metric synthesised against its own certificate
        (:func:`pipeline.synthesis.certified_metric`), starting from the Euclidean
        certificate's worst members and the goal's Jacobian; ``bound.refits`` rounds."""
        full = options["certificate"]
        # each round's certificate on a fifth of the budget: it only has to rank and cut
        settings = dataclasses.replace(full, budget=max(1000, full.budget // 5))
        report = synthesis.print_progress
        report(f"{system.name}: certifying a contraction metric on bound.box "
               f"(conditions {', '.join(f'{k:g}' for k in options['metric'].conditions)})")
        euclidean = certify.certify_system(system, low, high, field="bound.box",
                                           settings=settings)
        report(f"  Euclidean L: {euclidean.summary()}")
        goal = np.asarray(getattr(system, "goal", np.zeros(system.n)), dtype=float)
        start = np.concatenate([euclidean.worst_members,
                                system.jac_x(euclidean.worst_states, euclidean.worst_inputs),
                                system.jac_x(goal[None, :], np.zeros((1, system.p)))])
        certified = []
        for kappa in options["metric"].conditions:
            result = synthesis.certified_metric(
                system, low, high, start, kappa=kappa, settings=settings, field="bound.box",
                rounds=options["refits"], fit_tol=options["metric"].tol, progress=report)
            certified.append((result.metric, {**_certificate_params(result.certificate),
                                              "certificate_seconds": result.seconds,
                                              "certificate_rounds": len(result.rounds)},
                              f"certified on the box: {result.certificate.summary()}; "
                              f"cond(M) = {result.metric.condition:.3g}"))
        return certified


@dataclass(frozen=True)
class PRSBound:
    """``prs`` / ``prs_union``: reachable sets of the linear(ised) error's covariance.

    The error's dynamics are ∂f/∂x at the system's goal (u = 0). They are exact, and the
    tube ``guaranteed``, only if f is proved affine in x (a declared system's Jacobian tape,
    or the linear class; a Jacobian equal at sampled points is not a proof, since the sets
    carry no region) and the noise is Gaussian. The
    tube is measured in ``sqrt(eᵀ Σ_∞⁻¹ e)``, and its L is the error's contraction in that
    norm, ``‖Σ_∞^{-½} A Σ_∞^{½}‖₂`` (at most 1: the stationary covariance is a Lyapunov
    matrix of A), which the closed loop checks on its visited states like any other L.
    """

    union: bool

    @property
    def name(self) -> str:
        """``prs_union`` (all t) or ``prs`` (per time)."""
        return "prs_union" if self.union else "prs"

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """``rows`` (``prs_union`` only: the path constraints' rows by a union over rows and
        t, :class:`pipeline.prs.RowUnion`); any other key besides ``name`` must be null."""
        rows = raw.get("rows")
        if rows is not None and (not isinstance(rows, bool) or (rows and not self.union)):
            raise ParameterError("bound.rows", rows, "true or false (true: prs_union only)")
        for key, value in raw.items():
            if key not in ("name", "rows") and value is not None:
                raise ParameterError(f"bound.{key}", value, f"null (the {self.name} bound "
                                     "takes only rows)")
        return {"rows": bool(rows)}

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """The reachable sets of the run's error at δ over T."""
        system = request.system
        A = system.jac_x(_goal_state(system), np.zeros(system.p))
        # proved affine (a declared system's tape, or the linear class), else only sampled:
        # a sample inside the region says nothing of the dynamics outside it, where the
        # reachable sets reach too (they carry no region)
        proved = _proved_affine(system) or isinstance(system, Linear)
        linear = proved or self._is_linear(request, A)
        gaussian = request.covariance is not None
        W = (np.asarray(request.covariance, dtype=float) if gaussian
             else request.sigma**2 * np.eye(system.n))
        tube = prs.prs_tube(A, W, request.T, request.delta, union=self.union,
                            exact=proved and gaussian, rows=bool(options.get("rows")))
        assert tube.weight is not None
        root = shaped.symmetric_root(tube.weight)
        L = float(np.linalg.norm(root @ A @ np.linalg.inv(root), ord=2))
        why = ("exact: f is affine in x (proved) and the noise Gaussian" if proved and gaussian
               else "not a guarantee: " + (
                   "f is not affine in x (a linearisation at the goal)" if not linear else
                   "f is affine in x only at sampled states of the region (declare the "
                   "system to prove it)" if not proved else "the noise is not Gaussian"))
        return ResolvedBound(tube=tube, L=L, lipschitz_source=(
            f"{self.name}: covariance-propagated reachable sets of ∂f/∂x at the goal "
            f"(spectral radius {np.max(np.abs(np.linalg.eigvals(A))):.4g}), {why}; L is "
            f"the contraction in the tube's norm"))

    @staticmethod
    def _is_linear(request: BoundRequest, A: np.ndarray) -> bool:
        """Whether ∂f/∂x equals A at sampled states of the region and vertices of U."""
        system = request.system
        low, high = (np.asarray(v, dtype=float) for v in request.region)
        rng = np.random.default_rng(request.seed)
        states = rng.uniform(low, high, (200, system.n))
        corners = np.array(np.meshgrid(*zip(system.u_low, system.u_high, strict=True))
                           ).reshape(system.p, -1).T
        for u in corners:
            J = system.jac_x(states, np.broadcast_to(u, (states.shape[0], system.p)))
            if np.max(np.abs(J - A)) > 1e-12 * max(1.0, float(np.abs(A).max())):
                return False
        return True


@dataclass(frozen=True)
class ShapedBound:
    """``shaped``: the tube of :mod:`pipeline.shaped`, the tightest sound one we have.

    Where f is affine in x the error's Jacobian is one matrix and the tube uses it; that is
    proved for a declared system by its Jacobian's tape (no coordinate of (x, u) reaches it)
    and only sampled for a Python one (then the tube is labelled not guaranteed). Otherwise
    the metrics of ``liu_metric`` are fitted and the tube is in the least-eroding one.
    """

    name: str = "shaped"

    def parse_options(self, raw: Mapping[str, Any], T: int) -> dict[str, Any]:
        """``liu_metric``'s options (``eps`` and ``dt`` for the Liu tube it is compared
        with, ``metric`` for the fits)."""
        options = _parse_formula_options("liu", raw, T, extra=("metric",))
        options["metric"] = parse_metric_settings(raw.get("metric") or {})
        return options

    def resolve(self, request: BoundRequest, options: Mapping[str, Any]) -> ResolvedBound:
        """The one-Jacobian tube if f is affine in x, else the metric tube."""
        system = request.system
        if system.error_model(request.sigma) is not None:
            raise ParameterError("bound", self.name, f"liu, kohler or kohler_union "
                                 f"({system.name}'s error dynamics are exact)")
        liu_options = {k: v for k, v in options.items() if k != "metric"}
        noise = (np.asarray(request.covariance, dtype=float) if request.covariance is not None
                 else request.sigma**2 * np.eye(system.n))
        noise_words = ("the Gaussian noise's covariance" if request.covariance is not None
                       else f"σ² I (σ = {request.sigma:.4g})")
        J = system.jac_x(_goal_state(system), np.zeros(system.p))
        proved = _proved_affine(system)
        if proved or (not system.angle_indices and PRSBound._is_linear(request, J)):
            tube = shaped.jacobian_tube(J, noise, request.T, request.delta,
                                        guaranteed=proved, liu_options=liu_options)
            why = ("proved on its tape" if proved else
                   "only sampled, so not a guarantee (declare the system to prove it)")
            return ResolvedBound(tube=tube, L=float(tube.params["L_W"]), lipschitz_source=(
                f"shaped: f is affine in x ({why}); one Jacobian, noise {noise_words}; "
                f"L is its contraction in the tube's norm"))
        candidates = _region_metrics(request, options)
        metric, tube = select_metric(candidates, lambda m: shaped.metric_tube(
            m.M, m.L, noise, request.T, request.delta, liu_options=liu_options,
            params={"condition": m.condition, "metric_samples": m.samples,
                    "euclidean_L": m.euclidean_L}))
        source = (f"shaped in a metric: L_M sampled over {metric.samples} Jacobians (a lower "
                  f"bound on the supremum; cond(M) = {metric.condition:.3g}), noise "
                  f"{noise_words}")
        return ResolvedBound(tube=tube, L=metric.L, lipschitz_source=source, metric=metric)


def _proved_affine(system: System) -> bool:
    """Whether a declared system's Jacobian tape shows ∂f/∂x reads no coordinate (and no
    angle is wrapped, which would make the error's dynamics piecewise)."""
    if system.angle_indices or not certify.supports(system):
        return False
    tapes = getattr(system, "jacobian_tapes")()  # noqa: B009 - not on System
    return all(kind == "none" for kind in tapes.dependence)


def _goal_state(system: System) -> np.ndarray:
    """The state a linearisation is taken at: the system's goal, completed with zeros where
    the goal names fewer coordinates than the state has (the unicycle's is a position)."""
    goal = np.asarray(getattr(system, "goal", ()), dtype=float).ravel()
    state = np.zeros(system.n)
    state[:min(goal.size, system.n)] = goal[:system.n]
    return state


_REGISTRY: dict[str, Bound] = {}


def register(bound: Bound) -> Bound:
    """Make ``bound`` available to configs under its name."""
    if bound.name in _REGISTRY:
        raise ValueError(f"bound {bound.name!r} is already registered")
    _REGISTRY[bound.name] = bound
    return bound


def available() -> tuple[str, ...]:
    """Names of the bounds a run can erode with (formulas registered since included)."""
    return tuple(sorted(set(_REGISTRY) | set(tubes.available())))


def get(name: str) -> Bound:
    """The bound registered as ``name``.

    Raises
    ------
    ParameterError
        Naming the field ``bound`` and the registered names.
    """
    if name not in _REGISTRY and name in tubes.available():
        # a formula registered after this module was imported (a user's plugin module)
        register(FormulaBound(name))
    if name not in _REGISTRY:
        raise ParameterError("bound", name, f"one of {', '.join(available())} (a bound of "
                             "your own: register it with @pipeline.tubes.register in a module "
                             "listed under plugins)")
    return _REGISTRY[name]


for _name in tubes.available():
    register(FormulaBound(_name))
register(MetricBound())
register(CertifiedMetricBound())
register(CertifiedMetricBound(shaped=True))
register(PRSBound(union=False))
register(PRSBound(union=True))
register(ShapedBound())
