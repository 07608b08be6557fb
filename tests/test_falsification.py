"""The falsification suite (tests/falsification) against the certificate, and against itself.

Random declared systems over the whole grammar are certified and attacked by an oracle that
never reads the symbolic Jacobian (central differences of f, secants of f, 60-digit values);
the known hard cases are kept as fixed regressions; and the oracle is shown to catch a
certificate that halves its bound, one that certifies across a jump of f, and enclosures that
are wrong. ``python -m tests.falsification.run`` is the long run.

Shrinking is off (a failing example prints its whole reproducer; one of these examples takes
a few tenths of a second, and shrinking would take minutes): ``FALSIFICATION_SHRINK=1`` turns
it on.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
from collections import Counter
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings

import pipeline.certify as certify_module
from pipeline.certify import intervals
from pipeline.errors import ParameterError
from pipeline.systems import DeclaredSystem
from pipeline.systems.declared.expressions import FUNCTIONS
from tests.falsification import run
from tests.falsification.check import CheckSettings, Outcome, check_case, refusal_reason
from tests.falsification.evaluator import Model, to_float
from tests.falsification.oracle import OracleSettings, lower_bound
from tests.falsification.regressions import REGRESSIONS
from tests.falsification.strategies import Case, cases, random_case

_PHASES = (Phase.explicit, Phase.generate) + ((Phase.shrink,) if os.environ.get(
    "FALSIFICATION_SHRINK") else ())
_SETTINGS = dict(derandomize=True, deadline=None, database=None, phases=_PHASES,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
#: findings a test must never see: a crash, a refusal over several lines, and a certificate
#: on a box where f is not finite at sampled points (the certificate promises to refuse
#: wherever f may be undefined); others (an unverified excess) are the runner's to report
_DEFECTS = ("crash", "multiline_message", "certified_undefined")
REGRESSION = dict(REGRESSIONS)


def _kinds(items: list[dict[str, Any]]) -> set[str]:
    return {item["kind"] for item in items}


def _reproducer(case: Case, outcome: Outcome) -> str:
    return json.dumps({"case": case.to_json(), "status": outcome.status, "L": outcome.L,
                       "message": outcome.message, "violations": outcome.violations,
                       "findings": outcome.findings}, indent=1, default=str)


def assert_sound(case: Case, outcome: Outcome) -> None:
    """No violation, no crash, and a refusal in one line."""
    defects = [f for f in outcome.findings if f["kind"] in _DEFECTS]
    assert not outcome.violations and not defects, _reproducer(case, outcome)
    if outcome.status == "refused":
        assert outcome.message and "\n" not in outcome.message


# --- random systems ---------------------------------------------------------------------------

@settings(max_examples=100, **_SETTINGS)
@given(case=cases())
def test_random_systems_are_never_certified_below_the_oracle(case: Case) -> None:
    assert_sound(case, check_case(case))


@pytest.mark.slow
# 150 more (make test stays within its 10 minutes; make falsify runs 10 000)
@settings(max_examples=150, **_SETTINGS)
@given(case=cases())
def test_more_random_systems_are_never_certified_below_the_oracle(case: Case) -> None:
    assert_sound(case, check_case(case, CheckSettings(seed=1)))


# --- the known hard cases -----------------------------------------------------------------------

@pytest.mark.parametrize("name", list(REGRESSION))
def test_a_known_hard_case_is_certified_soundly_or_refused(name: str) -> None:
    assert_sound(REGRESSION[name], check_case(REGRESSION[name]))


def test_the_hard_cases_that_avoid_their_switches_are_certified_tightly() -> None:
    # continuous and smooth enough on these boxes: a refusal would be a (conservative) defect
    expected = {"abs-difference-narrow": 2.0, "bump-if-else-inside": 2.0, "wrap": 0.95,
                "floor": 1.0, "smooth-peak": 1.5, "clip-saturated-box": 1.0}
    for name, L in expected.items():
        outcome = check_case(REGRESSION[name])
        assert outcome.status == "certified", f"{name}: {outcome.message}"
        assert L <= outcome.L <= L + 2e-3, f"{name}: {outcome.L}"


# --- the oracle catches what it must ---------------------------------------------------------

@pytest.fixture
def halved(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every certificate claims half its bound."""
    original = certify_module.certify_system

    def half(*args: Any, **kwargs: Any) -> certify_module.Certificate:
        certificate = original(*args, **kwargs)
        return dataclasses.replace(certificate, L=certificate.L / 2)

    monkeypatch.setattr(certify_module, "certify_system", half)


@pytest.mark.usefixtures("halved")
def test_the_oracle_catches_a_certificate_that_halves_its_bound() -> None:
    caught = Counter()
    for name, case in REGRESSIONS:
        outcome = check_case(case)
        if outcome.status != "certified" or outcome.L < 1e-6:
            continue
        assert outcome.violations, f"{name}: L = {outcome.L} (halved) was not caught"
        caught.update(_kinds(outcome.violations))
    # the Jacobian's lower bound and the secants both see it
    assert caught["jacobian"] >= 5 and caught["secant"] >= 5, caught


@pytest.mark.usefixtures("halved")
def test_the_oracle_catches_halved_random_certificates() -> None:
    caught = certified = 0
    for index in range(25):
        outcome = check_case(random_case(7, index), index=index)
        if outcome.status == "certified" and outcome.oracle is not None \
                and outcome.oracle > 1e-3:
            certified += 1
            caught += bool(_kinds(outcome.violations) & {"jacobian", "secant"})
    assert certified >= 10 and caught == certified, (caught, certified)


def test_the_secant_check_catches_a_certificate_across_a_jump(monkeypatch: pytest.MonkeyPatch
                                                              ) -> None:
    # p + 0.1 floor(p/10) on [5, 15]: ∂f/∂p = 1 wherever it exists, f jumps by 0.1 at 10;
    # a certificate with L = 1 there is wrong, and only the secants can tell
    smooth = DeclaredSystem({"name": "smooth", "states": ["p"], "inputs": ["u1"],
                             "u_max": 0.1, "next": {"p": "p + u1"}})
    template = certify_module.certify_system(smooth, [5.0], [15.0], field="box")
    monkeypatch.setattr(certify_module, "certify_system",
                        lambda *args, **kwargs: dataclasses.replace(template, L=1.0))
    outcome = check_case(REGRESSION["floor-across-10"])
    assert outcome.status == "certified"
    assert "jacobian" not in _kinds(outcome.violations)
    assert "secant" in _kinds(outcome.violations), outcome.violations


def test_the_enclosure_check_catches_a_shifted_enclosure(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    original = intervals.enclose

    def shifted(tape: Any, lo: np.ndarray, hi: np.ndarray) -> Any:
        out_lo, out_hi, jumps = original(tape, lo, hi)
        gap = out_hi - out_lo + 1e-6 * (1 + np.abs(out_hi))
        return out_lo + gap, out_hi + gap, jumps

    monkeypatch.setattr(intervals, "enclose", shifted)
    outcome = check_case(REGRESSION["smooth-peak"])
    assert {"enclosure_f", "enclosure_J"} <= _kinds(outcome.violations), outcome.violations


def test_the_enclosure_check_catches_a_missed_interior_maximum(monkeypatch: pytest.MonkeyPatch
                                                               ) -> None:
    # an "extension" that hulls the values at the box's two ends: J = 1 + 0.5 cos(θ - 0.3)
    # peaks inside [-1, 1], so the whole box's enclosure misses points near θ = 0.3
    original = intervals.enclose

    def ends_only(tape: Any, lo: np.ndarray, hi: np.ndarray) -> Any:
        (a, _, jumps), (b, _, _) = original(tape, lo, lo), original(tape, hi, hi)
        return np.minimum(a, b), np.maximum(a, b), jumps

    monkeypatch.setattr(intervals, "enclose", ends_only)
    outcome = check_case(REGRESSION["smooth-peak"],
                         CheckSettings(oracle=OracleSettings(points_per_box=8)))
    assert "enclosure_J" in _kinds(outcome.violations), outcome.violations


def test_the_lower_bound_finds_an_interior_peak_and_a_narrow_plateau() -> None:
    # smooth-peak: sup 1.5 at θ = 0.3, inside the box; abs-difference: J = 2 only on (0, 0.2)
    for name, expected in (("smooth-peak", 1.5), ("abs-difference", 2.0)):
        case = REGRESSION[name]
        system = DeclaredSystem(case.declaration)
        bound = lower_bound(system, Model(case.declaration), np.array(case.low),
                            np.array(case.high), None, np.arange(system.n), OracleSettings(),
                            np.random.default_rng(0))
        assert expected - 1e-9 <= bound.value <= expected + 1e-12, (name, bound)


# --- the oracle's own parts --------------------------------------------------------------------

def test_the_evaluator_agrees_with_the_declared_system() -> None:
    # the 60-digit f and J against CasADi's (the symbolic Jacobian is fine here: this checks
    # the evaluator, not the certificate)
    rng = np.random.default_rng(0)
    values = jacobians = 0
    for index in range(150):
        case = random_case(99, index)
        try:
            system = DeclaredSystem(case.declaration)
        except ParameterError:
            continue
        model = Model(case.declaration, getattr(system, "gain", None))
        low, high = np.array(case.low), np.array(case.high)
        for _ in range(3):
            x = rng.uniform(low, high)
            u = rng.uniform(system.u_low, system.u_high)
            precise = model.value(x, u)
            with np.errstate(all="ignore"):
                double = system.step(x[None], u[None])[0]
                symbolic = system.jac_x(x[None], u[None])[0]
            if precise is None or not np.all(np.isfinite(double)):
                continue
            np.testing.assert_allclose(precise, double, rtol=1e-9, atol=1e-12,
                                       err_msg=json.dumps(case.to_json()))
            values += 1
            J = model.jacobian(x, u)
            if J is not None and np.all(np.isfinite(symbolic)):
                np.testing.assert_allclose(to_float(J), symbolic, rtol=1e-7, atol=1e-9,
                                           err_msg=json.dumps(case.to_json()))
                jacobians += 1
    assert values >= 250 and jacobians >= 200, (values, jacobians)


def test_the_generator_reaches_the_whole_grammar() -> None:
    texts, counts = [], Counter()
    for index in range(4000):
        case = random_case(123, index)
        d = case.declaration
        kind = "rate" if "rate" in d else "next"
        texts += list(d[kind].values()) + list((d.get("definitions") or {}).values())
        counts.update({f"n={len(d['states'])}", f"p={len(d['inputs'])}", kind,
                       d.get("integrator", ""), "params" * ("params" in d),
                       "definitions" * ("definitions" in d), "lqr" * ("stabiliser" in d),
                       "S" * (case.factor is not None), "rows" * (case.rows is not None),
                       "input_box" * ("input_box" in d)})
        widths = np.subtract(case.high, case.low)
        counts.update({"narrow" * bool(np.any(widths < 1e-2)),
                       "tiny" * bool(np.any((widths > 0) & (widths < 1e-5))),
                       "point" * bool(np.any(widths == 0)), "wide" * bool(np.any(widths > 2))})
    text = "\n".join(texts)
    for name in FUNCTIONS:
        assert f"{name}(" in text, name
    for token in (" + ", " - ", "*", "/", "**", " < ", " <= ", " > ", " >= ", " and ", " or ",
                  "not ", " if ", " else ", "pi"):
        assert token in text, token
    for wanted in ("n=1", "n=2", "n=3", "n=4", "p=1", "p=2", "rate", "next", "euler", "rk4",
                   "params", "definitions", "lqr", "S", "rows", "input_box", "narrow", "tiny",
                   "point", "wide"):
        assert counts[wanted] > 0, wanted
    # the shapes of the known hard cases arise by themselves
    shapes = {
        "clip of a sum": r"clip\([^()]*[+-] [^()]*, -?[\d.]+, [\d.]+\)",
        "difference of kinks": r"abs\(\w+( - [\d.]+)?\) - abs\(\w+ - [\d.]+\)",
        "if_else on a bump": r"if_else\(fmax\([\d.]+ - abs\(\w+\), 0\)",
        "wrap of a state": r"wrap\(\w+\)",
        "floor of a state / 10": r"floor\(\w+/10\)",
        "variable exponent": r"\(\w+ - [\d.]+\)\*\*\w+",
        "chained comparison": r"[\d.]+ < [^<]+ < [\d.]+",
        "a value as a condition": r"if_else\((?!fmax)\w+\(",
        "saturated increment": r"\w+ \+ [\d.]+\*clip\(",
    }
    for shape, pattern in shapes.items():
        assert re.search(pattern, text), shape


def test_the_refusal_reason_groups_by_the_blamed_operation() -> None:
    message = ("box = {'low': [5.0], 'high': [15.0]} is invalid: allowed a box the "
               "certificate can bound for t: f may jump or be undefined there, so no bound "
               "on its Jacobian bounds its Lipschitz constant: system.next.p: floor may "
               "switch (near p = 10.0006, u1 = -0.09)")
    assert refusal_reason(message, ("p", "u1")) == \
        "f may jump or be undefined / floor may switch"


def test_a_run_is_written_atomically_and_resumes(tmp_path: Any) -> None:
    out = tmp_path / "falsification.json"
    common = ["--seed", "3", "--out", str(out), "--quiet", "--budget", "300", "--chunk", "2"]
    run.main(["--systems", "3", *common])
    first = json.loads(out.read_text())
    assert first["summary"]["systems"] == 3
    run.main(["--systems", "5", *common])
    second = json.loads(out.read_text())
    assert [r["index"] for r in second["records"]] == list(range(5))
    assert [s["cases"] for s in second["meta"]["sessions"]] == [3, 2]
    assert second["records"][:3] == first["records"]
    assert not list(tmp_path.glob(".*.tmp"))


# --- the second-order bound -------------------------------------------------------------------

@pytest.mark.slow
@settings(max_examples=120, **_SETTINGS)
@given(case=cases())
def test_random_smooth_systems_are_never_certified_below_the_oracle_to_second_order(
        case: Case) -> None:
    from tests.falsification.check import is_smooth

    try:
        smooth = is_smooth(DeclaredSystem(case.declaration))
    except Exception:  # a declaration the first test reports; not this one's concern
        smooth = False
    if not smooth:
        return
    outcome = check_case(case, CheckSettings(second_order=True))
    assert_sound(case, outcome)


def test_the_second_order_bound_is_refused_for_a_non_smooth_f_and_tighter_for_a_smooth_one():
    import yaml

    from pipeline.compose import CONF_DIR

    cartpole = DeclaredSystem(yaml.safe_load((CONF_DIR / "system" / "cartpole.yaml")
                                             .read_text()))
    box = ([-1.2, -0.6, -0.15, -0.6], [0.2, 0.6, 0.15, 0.6])
    first, second = (certify_module.certify_system(
        cartpole, *box, field="box", settings=certify_module.CertificateSettings(
            budget=400, second_order=order)) for order in (False, True))
    # both bound the same supremum from above; the second-order one by less at equal budget
    # (measured: 0.023 against 0.042 over the sampled value)
    assert second.L >= second.sampled and first.L >= first.sampled
    assert second.L - max(first.sampled, second.sampled) < 0.7 * (
        first.L - max(first.sampled, second.sampled))
    clipped = yaml.safe_load((CONF_DIR / "system" / "saturated_double_integrator.yaml")
                             .read_text())
    with pytest.raises(ParameterError, match=r"second-order bound needs f built of smooth "
                                             r"operations; it uses .*F(MIN|MAX)"):
        certify_module.certify_system(
            DeclaredSystem(clipped), clipped["lipschitz_region"]["low"],
            clipped["lipschitz_region"]["high"], field="box",
            settings=certify_module.CertificateSettings(budget=50, second_order=True))
