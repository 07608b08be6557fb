"""One falsification attempt end to end: declare, certify, attack, judge.

A *violation* is evidence that a certificate or an enclosure is wrong:

- ``jacobian``: the verified lower bound (the 60-digit ‖S J S⁻¹‖₂ at a point of box × U)
  exceeds the certified L by more than ``margin·max(1, L)``;
- ``secant``: a verified secant ratio of f exceeds L by as much, on a segment where f is
  defined (a certified L must be a Lipschitz constant of f: the certificate refuses jumps);
- ``enclosure_f`` / ``enclosure_J``: an interval enclosure misses a 60-digit value of f or
  ∂f/∂x (beyond the folded-constant tolerance); ``enclosure_pieces_f`` / ``_J``: no piece of
  the piecewise enclosure holds the value;
- ``nan_bound``: a certificate with L = NaN.

*Findings* are oddities that are not (yet) proof of a wrong bound: a multi-line refusal, a
certificate on a box where f is undefined at sampled points, a central-difference value
above L that could not be verified at 60 digits, evaluator mismatches (a defect of this
oracle), a crash (an exception other than ParameterError). Enclosure misses below the
tolerance are only counted (``Outcome.ulp_misses``).
"""

from __future__ import annotations

import math
import re
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

import pipeline.certify as certify_module
from pipeline.certify import Certificate, CertificateSettings
from pipeline.errors import ParameterError
from pipeline.systems import DeclaredSystem
from pipeline.systems.tape import SMOOTH_OPERATIONS
from tests.falsification.evaluator import Model
from tests.falsification.oracle import (
    OracleSettings,
    check_enclosures,
    lower_bound,
    secant_bound,
)
from tests.falsification.strategies import Case

__all__ = ["CheckSettings", "Outcome", "certify_case", "check_case", "json_safe",
           "refusal_reason"]


@dataclass(frozen=True)
class CheckSettings:
    """The certificate's settings and the oracle's.

    Attributes
    ----------
    tol, budget : float, int
        The certificate's ``CertificateSettings``.
    margin : float
        A violation needs the oracle above ``L + margin·max(1, L)``.
    oracle : OracleSettings
    seed : int
        The oracle's random points (with the case's own index, when the runner gives one).
    """

    tol: float = 1e-3
    budget: int = 2000
    #: certify with the second-order bound too, on a case whose f is smooth
    second_order: bool = False
    margin: float = 1e-7
    oracle: OracleSettings = field(default_factory=OracleSettings)
    seed: int = 0


@dataclass
class Outcome:
    """What happened to one case.

    Attributes
    ----------
    status : str
        ``rejected`` (at declaration), ``certified``, ``refused`` or ``crashed``.
    message : str or None
        The refusal or rejection message (the exception, for a crash).
    L, sampled : float or None
        The certificate's bound and its own sampled value.
    lower, lower_point : float, list or None
        The verified lower bound and where.
    fd_lower : float or None
        The best central-difference value (unverified).
    secant : float or None
    secant_pair : dict or None
    violations, findings : list of dict
        Each with a ``kind``.
    ulp_misses : int
        Enclosure misses below the tolerance (folded constants; not violations).
    seconds, certificate_seconds : float
    """

    status: str
    message: str | None = None
    L: float | None = None
    sampled: float | None = None
    lower: float | None = None
    lower_point: list[float] | None = None
    fd_lower: float | None = None
    secant: float | None = None
    secant_pair: dict[str, Any] | None = None
    violations: list[dict[str, Any]] = field(default_factory=list)
    findings: list[dict[str, Any]] = field(default_factory=list)
    ulp_misses: int = 0
    seconds: float = 0.0
    certificate_seconds: float = 0.0

    @property
    def oracle(self) -> float | None:
        """The oracle's best verified lower bound (Jacobian or secant)."""
        values = [v for v in (self.lower, self.secant) if v is not None and np.isfinite(v)]
        return max(values) if values else None

    @property
    def ratio(self) -> float | None:
        """``L / oracle`` for a certificate (how loose it is; None without a positive oracle)."""
        oracle = self.oracle
        if self.L is None or oracle is None or oracle <= 0:
            return None
        return self.L / oracle

    def to_json(self) -> dict[str, Any]:
        """The outcome as plain data (floats, lists, dicts)."""
        raw = asdict(self)
        raw["oracle"], raw["ratio"] = self.oracle, self.ratio
        return json_safe(raw)


def json_safe(value: Any) -> Any:
    """Plain JSON data: numpy scalars as Python numbers, non-finite floats as strings.

    Parameters
    ----------
    value : nested dicts, lists, tuples and scalars

    Returns
    -------
    The same structure.
    """
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    return value


def _normalised(text: str, names: tuple[str, ...], count: int) -> str:
    words = []
    for word in text.split()[:count]:
        core = word.strip(",.;:()'")
        if core in names:
            word = word.replace(core, "<name>")
        elif re.fullmatch(r"[-+]?\d[\d.e+-]*", core):
            word = word.replace(core, "<n>")
        words.append(word)
    return " ".join(words)


def refusal_reason(message: str, names: tuple[str, ...] = ()) -> str:
    """A refusal's reason in its first few words, names and numbers replaced (for grouping),
    and the operation it blames when it names one (``system.next.x1: floor may switch``).

    Parameters
    ----------
    message : str
        The ParameterError's message.
    names : tuple of str
        State and input names (replaced by ``<name>``).

    Returns
    -------
    str
    """
    reason = message.split(" is invalid: allowed ", 1)[-1]
    reason = re.sub(r"^a box the certificate can bound for \S+?: ", "", reason)
    head = _normalised(reason, names, 6)
    blamed = re.search(r"system\.\w+\.\w+: (.+?)(?: \(near|$)", reason)
    if blamed:
        head += " / " + _normalised(blamed.group(1), names, 10)
    return head


def certify_case(system: DeclaredSystem, case: Case, settings: CheckSettings) -> Certificate:
    """The certificate under test on the case's box (``pipeline.certify.certify_system``,
    looked up at call time so that a test can replace it).

    Parameters
    ----------
    system : DeclaredSystem
    case : Case
    settings : CheckSettings

    Returns
    -------
    Certificate

    Raises
    ------
    ParameterError
        The certificate's refusal.
    """
    certify: Callable[..., Certificate] = certify_module.certify_system
    second_order = settings.second_order and is_smooth(system)
    return certify(system, list(case.low), list(case.high), field="box",
                   settings=CertificateSettings(tol=settings.tol, budget=settings.budget,
                                                second_order=second_order),
                   factor=case.factor_array(), rows=case.rows)


def is_smooth(system: DeclaredSystem) -> bool:
    """Whether f is built of smooth operations only (the second-order bound's condition)."""
    return all(i.op in SMOOTH_OPERATIONS for i in system.jacobian_tapes().successor.instructions)


def _crash(stage: str, error: BaseException) -> dict[str, Any]:
    lines = traceback.format_exception_only(type(error), error)
    return {"kind": "crash", "stage": stage, "error": "".join(lines).strip()[:2000]}


def check_case(case: Case, settings: CheckSettings | None = None, index: int = 0) -> Outcome:
    """Declare, certify and attack one case.

    Parameters
    ----------
    case : Case
    settings : CheckSettings, optional
    index : int
        Mixed into the oracle's seed (the runner's case index).

    Returns
    -------
    Outcome
    """
    settings = settings or CheckSettings()
    start = time.perf_counter()
    rng = np.random.default_rng([settings.seed, index, 0xF415])
    try:
        system = DeclaredSystem(case.declaration)
        system.jacobian_tapes()
    except ParameterError as error:
        return Outcome("rejected", str(error), seconds=time.perf_counter() - start)
    except Exception as error:  # a crash is a finding: report it, keep going
        outcome = Outcome("crashed", str(error), seconds=time.perf_counter() - start)
        outcome.findings.append(_crash("declaration", error))
        return outcome
    model = Model(case.declaration, getattr(system, "gain", None))
    low, high = np.array(case.low, dtype=float), np.array(case.high, dtype=float)
    rows = np.arange(system.n) if case.rows is None else np.array(case.rows, dtype=int)
    S = case.factor_array()

    began = time.perf_counter()
    try:
        certificate = certify_case(system, case, settings)
        outcome = Outcome("certified", L=float(certificate.L),
                          sampled=float(certificate.sampled))
    except ParameterError as error:
        outcome = Outcome("refused", str(error))
        if "\n" in str(error):
            outcome.findings.append({"kind": "multiline_message", "message": str(error)})
    except Exception as error:
        outcome = Outcome("crashed", str(error))
        outcome.findings.append(_crash("certificate", error))
    outcome.certificate_seconds = time.perf_counter() - began

    enclosures = check_enclosures(system, model, low, high, settings.oracle, rng)
    for miss in enclosures.misses[:3]:
        outcome.violations.append(dict(miss, kind=f"enclosure_{miss['tape']}"))
    # below the tolerance: CasADi folds constants of the derivative formulas in doubles
    # (the J of x + 0.2*x is the double 1.2, not 1 + 0.2): counted, not reported
    outcome.ulp_misses = enclosures.ulp_count
    if enclosures.unsupported:
        outcome.findings.append({"kind": "unsupported", "message": enclosures.unsupported})

    if outcome.status == "certified":
        _attack(outcome, system, model, low, high, S, rows, settings, rng)
    outcome.seconds = time.perf_counter() - start
    return outcome


def _attack(outcome: Outcome, system: DeclaredSystem, model: Model, low: np.ndarray,
            high: np.ndarray, S: np.ndarray | None, rows: np.ndarray, settings: CheckSettings,
            rng: np.random.Generator) -> None:
    """The oracle against a certificate: lower bounds, secants, and the judgement."""
    assert outcome.L is not None
    L = outcome.L
    if math.isnan(L):
        outcome.violations.append({"kind": "nan_bound", "L": "nan"})
        return
    allowed = L + settings.margin * max(1.0, abs(L))
    n = system.n
    bound = lower_bound(system, model, low, high, S, rows, settings.oracle, rng)
    outcome.lower, outcome.lower_point = bound.value, bound.point
    outcome.fd_lower = bound.fd_value
    if bound.value > allowed:
        assert bound.point is not None
        outcome.violations.append({
            "kind": "jacobian", "L": L, "oracle": bound.value,
            "x": bound.point[:n], "u": bound.point[n:]})
    elif bound.fd_value > allowed and bound.fd_point_value is None:
        assert bound.fd_point is not None
        outcome.findings.append({"kind": "unverified_excess", "L": L, "fd": bound.fd_value,
                                 "x": bound.fd_point[:n], "u": bound.fd_point[n:]})
    if bound.undefined:
        assert bound.undefined_point is not None
        outcome.findings.append({"kind": "certified_undefined", "samples": bound.undefined,
                                 "x": bound.undefined_point[:n],
                                 "u": bound.undefined_point[n:]})
    for bad in bound.mismatches[:1]:
        outcome.findings.append(dict(bad, kind="evaluator_mismatch"))

    secant = secant_bound(system, model, low, high, S, rows, settings.oracle, rng)
    outcome.secant = secant.value
    pair = {"x": secant.x, "y": secant.y, "u": secant.u}
    outcome.secant_pair = pair if secant.x is not None else None
    if secant.value > allowed:
        kind = "secant_undefined_between" if secant.undefined_between else "secant"
        record = dict(pair, kind=kind, L=L, oracle=secant.value)
        (outcome.findings if secant.undefined_between else outcome.violations).append(record)
