"""Systems declared in YAML, user classes by ``_target_`` and bounds from ``plugins``."""

from __future__ import annotations

import pickle
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import yaml

from pipeline import config
from pipeline.compose import CONF_DIR, check_group_choices, compose_raw, group_options
from pipeline.config import flatten
from pipeline.errors import ParameterError
from pipeline.systems import (
    DeclaredSystem,
    PlanarQuadrotor,
    Unicycle,
    UnicycleLookahead,
    locate_class,
)
from pipeline.tasks.closed_loop import run_closed_loop


def declaration(name: str) -> dict:
    return yaml.safe_load((CONF_DIR / "system" / f"{name}.yaml").read_text())


def hand_written(name: str):
    raw = compose_raw(f"system={name}")["system"]
    return {"unicycle": Unicycle, "quadrotor": PlanarQuadrotor,
            "unicycle_lookahead": UnicycleLookahead}[name](**raw["params"])


PAIRS = [("unicycle", "unicycle_declared"), ("quadrotor", "quadrotor_declared"),
         ("unicycle_lookahead", "unicycle_lookahead_declared")]


@pytest.mark.parametrize(("hand", "declared"), PAIRS)
def test_declared_paper_systems_equal_their_classes(hand: str, declared: str) -> None:
    cls, decl = hand_written(hand), DeclaredSystem(declaration(declared))
    rng = np.random.default_rng(3)
    x = rng.uniform(-4, 4, (5000, cls.n))
    u = rng.uniform(cls.u_low, cls.u_high, (5000, cls.p))
    np.testing.assert_allclose(decl.step(x, u), cls.step(x, u), rtol=0, atol=1e-12)
    np.testing.assert_allclose(decl.jac_x(x, u), cls.jac_x(x, u), rtol=0, atol=1e-12)
    np.testing.assert_allclose(decl.jac_u(x, u), cls.jac_u(x, u), rtol=0, atol=1e-12)
    # the small batches the MPC asks for go through CasADi buffers: the same numbers
    for count in (1, 2, 7):
        np.testing.assert_allclose(decl.jac_x(x[:count], u[:count]),
                                   cls.jac_x(x[:count], u[:count]), rtol=0, atol=1e-12)
    inputs = rng.uniform(cls.u_low, cls.u_high, (20, cls.p))
    rollouts = cls.rollout(x[:2], inputs)
    np.testing.assert_allclose(decl.rollout(x[:2], inputs), rollouts, rtol=0, atol=1e-12)
    for a, b in zip(decl.linearise(rollouts, inputs), cls.linearise(rollouts, inputs),
                    strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
    assert decl.angle_indices == cls.angle_indices and decl.n == cls.n and decl.p == cls.p
    np.testing.assert_array_equal(decl.u_low, cls.u_low)
    np.testing.assert_allclose(decl.body_position(x), cls.body_position(x), rtol=0, atol=1e-12)


def test_declared_lqr_is_the_quadrotor_gain() -> None:
    cls, decl = hand_written("quadrotor"), DeclaredSystem(declaration("quadrotor_declared"))
    np.testing.assert_allclose(decl.gain, cls.gain, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(decl.riccati, cls.riccati, rtol=1e-10)


def _closed_loop(*overrides: str):
    raw = compose_raw(*overrides, "sim.noise=false")
    cfg = config.parse(raw)
    return run_closed_loop(cfg, flatten(raw)).loop


@pytest.mark.slow
@pytest.mark.parametrize(("scenario", "declared", "extra"), [
    ("unicycle_gap", "unicycle_declared", ()),
    ("quadrotor_obstacle", "quadrotor_declared", ("T=300",)),
])
def test_declared_closed_loops_match_the_classes(scenario, declared, extra) -> None:
    hand = _closed_loop(f"scenario={scenario}", *extra)
    decl = _closed_loop(f"scenario={scenario}", f"system={declared}", *extra)
    # the Jacobians differ in the last bits (1e-15); the interior-point solves carry that to
    # about 1e-8 over the run (measured on the unicycle, whose solver runs without
    # equilibration: 1.1e-8 in X and 1.1e-7 in u, both at its last steps)
    np.testing.assert_allclose(decl.X, hand.X, rtol=0, atol=1e-7)
    np.testing.assert_allclose(decl.u, hand.u, rtol=0, atol=1e-6)


def test_declared_system_pickles_and_runs_the_same() -> None:
    decl = DeclaredSystem(declaration("unicycle_declared"))
    copy = pickle.loads(pickle.dumps(decl))
    x, u = np.array([[1.0, 2.0, 0.3]]), np.array([[0.1, -0.2]])
    np.testing.assert_array_equal(copy.step(x, u), decl.step(x, u))


def test_rk4_integrates_a_linear_rate_to_fourth_order() -> None:
    decl = DeclaredSystem({"name": "decay", "states": ["x"], "inputs": ["u"], "u_max": 1.0,
                           "params": {"a": -2.0}, "eta": 0.1, "integrator": "rk4",
                           "rate": {"x": "a * x + u"}})
    z = -0.2
    # RK4 on ẋ = a x is the Taylor polynomial of exp(η a) to order 4
    expected = 1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24
    assert decl.step(np.array([1.0]), np.array([0.0]))[0] == pytest.approx(expected, abs=1e-15)
    assert decl.jac_x(np.array([3.0]), np.array([0.5]))[0, 0] == pytest.approx(expected,
                                                                               abs=1e-15)


def test_angles_are_wrapped_and_rollouts_stay_continuous() -> None:
    decl = DeclaredSystem({"name": "spin", "states": ["theta"], "inputs": ["w"], "u_max": 10.0,
                           "angles": ["theta"], "next": ["theta + w"]})
    assert decl.step(np.array([3.0]), np.array([1.0]))[0] == pytest.approx(4.0 - 2 * np.pi)
    states = decl.rollout(np.array([[3.0]]), np.full((3, 1), 1.0))
    np.testing.assert_allclose(states[:, 0, 0], [3.0, 4.0, 5.0, 6.0])


BASE = {"name": "toy", "states": ["p", "v"], "inputs": ["f"], "u_max": 1.0,
        "params": {"c": 0.5}, "eta": 0.1, "rate": {"p": "v", "v": "f - c * v"}}


def refused(**changes) -> ParameterError:
    spec = {**BASE, **changes}
    with pytest.raises(ParameterError) as info:
        raw = compose_raw()
        raw["system"] = {**spec, "T": 10, "x0": [0.0, 0.0],
                         "noise_variance": {"literal": 1e-3, "eta_squared": 1e-3},
                         "lipschitz_region": {"low": [-1, -1], "high": [1, 1]}}
        config.parse({**raw, "lipschitz": "estimated"})
    message = str(info.value)
    assert "\n" not in message
    return info.value


@pytest.mark.parametrize(("changes", "field", "says"), [
    ({"rate": {"p": "v", "v": "foo(f)"}}, "system.rate.v", "unknown function 'foo'"),
    ({"rate": {"p": "v", "v": "f - drag * v"}}, "system.rate.v", "unknown name 'drag'"),
    ({"rate": ["v"]}, "system.rate", "2 expressions, one per state"),
    ({"rate": {"p": "v"}}, "system.rate", "missing: ['v']"),
    ({"params": {"c": float("inf")}}, "system.params.c", "a number"),
    ({"params": {"c": "0.5"}}, "system.params.c", "a number"),
    ({"rate": {"p": "v", "v": "__import__('os')"}}, "system.rate.v",
     "unknown function '__import__'"),
    ({"rate": {"p": "v", "v": "__import__('os').system('true')"}}, "system.rate.v",
     "only calls of the listed"),
    ({"rate": {"p": "v", "v": "np.sin(v)"}}, "system.rate.v", "only calls of the listed"),
    ({"rate": {"p": "v", "v": "(lambda: 1)()"}}, "system.rate.v", "only calls of the listed"),
    ({"rate": {"p": "v", "v": "f.real"}}, "system.rate.v", "Attribute syntax"),
    ({"rate": {"p": "v", "v": "v ^ 2"}}, "system.rate.v", "write '**'"),
    ({"rate": {"p": "v", "v": "sin(v, f)"}}, "system.rate.v", "sin takes 1 argument"),
    ({"rate": {"p": "v", "v": "log(p)"}}, "system.rate.v", "finite, with finite derivatives"),
    ({"rate": {"p": "v", "v": "f"}, "extra": 1}, "system.extra", "a key of a declared"),
    ({"integrator": "rk5"}, "system.integrator", "one of euler, rk4"),
    ({"stabiliser": {"kind": "lqr", "q": [1, 1], "r": [1]}, "rate": {"p": "v", "v": "f + 1"}},
     "system.goal", "an equilibrium"),
])
def test_bad_declarations_are_refused_in_one_line(changes, field, says) -> None:
    error = refused(**changes)
    assert error.field == field, str(error)
    assert says in str(error), str(error)


def test_an_unstabilisable_lqr_is_refused() -> None:
    # a kinematic car at rest: its heading cannot be moved by the inputs there (Brockett)
    with pytest.raises(ParameterError, match=r"system.stabiliser.*stabilising solution"):
        DeclaredSystem({"name": "car", "states": ["x", "y", "th"], "inputs": ["v", "w"],
                        "u_max": 1.0, "eta": 0.1, "rate": ["v * cos(th)", "v * sin(th)",
                                                           "v * w"],
                        "stabiliser": {"kind": "lqr", "q": [1, 1, 1], "r": [1, 1]}})


USER_MODULE = '''
import numpy as np
from pipeline import tubes
from pipeline.systems import Linear, System


class Drift(Linear):
    """A user's system class: x+ = a x + u."""

    name = "drift"

    def __init__(self, a: float = 0.9) -> None:
        super().__init__(A=[[a]], B=[[1.0]], u_max=1.0)


class NotASystem:
    pass


@tubes.register("double_liu")
def double_liu(*, L, sigma, n, T, delta):
    base = tubes.compute("liu", L=L, sigma=sigma, n=n, T=T, delta=delta)
    return tubes.Tube(name="double_liu", radii=2 * base.radii, trajectory_level=True,
                      guaranteed=True, delta=delta, params={})
'''


@pytest.fixture(scope="module")
def user_module(tmp_path_factory):
    # imported once: its bound registers itself in the process-wide registry
    where = tmp_path_factory.mktemp("user_code")
    name = "user_plugins_for_tests"
    (where / f"{name}.py").write_text(USER_MODULE)
    sys.path.insert(0, str(where))
    yield name
    sys.path.remove(str(where))
    # the registries are process-wide: leave them as the other tests expect them
    from pipeline import bounds, tubes

    tubes._REGISTRY.pop("double_liu", None)
    bounds._REGISTRY.pop("double_liu", None)
    sys.modules.pop(name, None)


def _with_system(system: dict, *overrides: str) -> dict:
    raw = compose_raw(*overrides)
    raw["system"] = {"T": 20, "x0": [1.0], "noise_variance": {"literal": 1e-3,
                                                              "eta_squared": 1e-3},
                     "lipschitz_region": {"low": [-2.0], "high": [2.0]}, **system}
    raw["lipschitz"] = "estimated"
    return raw


def test_a_target_class_and_a_plugin_bound_run(user_module) -> None:
    from pipeline.tasks.tube_comparison import compare

    raw = _with_system({"name": "drift", "_target_": f"{user_module}.Drift",
                        "params": {"a": 0.8}}, "delta=1e-2", "tubes.empirical_samples=500")
    raw["plugins"] = [user_module]
    raw["tubes"]["compare"] = ["liu", "double_liu"]
    cfg = config.parse(raw)
    assert cfg.system.build().A[0, 0] == 0.8
    summary = compare(cfg).summary.set_index("bound")
    assert summary.loc["double_liu", "r_T"] == pytest.approx(2 * summary.loc["liu", "r_T"])
    raw["bound"] = {"name": "double_liu"}
    assert config.parse(raw).bound.name == "double_liu"


@pytest.mark.parametrize(("target", "says"), [
    ("{module}.NotASystem", "is a type, not a System"),
    ("{module}.Missing", "has no Missing"),
    # found (or not) on the path before anything is imported
    ("no_such_package.robots.Bicycle", "no module no_such_package on the path"),
    ("pipeline.systems.System", "is abstract"),
])
def test_bad_targets_are_refused_in_one_line(user_module, target, says) -> None:
    raw = _with_system({"name": "x", "_target_": target.format(module=user_module)})
    with pytest.raises(ParameterError, match=r"system._target_") as info:
        config.parse(raw)
    assert says in str(info.value) and "\n" not in str(info.value)


def test_unregistered_bound_and_missing_plugin_are_refused(user_module) -> None:
    raw = compose_raw()
    raw["bound"] = {"name": "never_registered"}
    with pytest.raises(ParameterError, match=r"^bound = 'never_registered'.*plugins"):
        config.parse(raw)
    raw = compose_raw()
    raw["plugins"] = ["no_such_module_here"]
    with pytest.raises(ParameterError, match=r"^plugins\[0\] = 'no_such_module_here'"):
        config.parse(raw)


def test_a_user_conf_dir_adds_options(tmp_path: Path) -> None:
    (tmp_path / "system").mkdir()
    (tmp_path / "system" / "mine.yaml").write_text(textwrap.dedent("""
        name: mine
        T: 10
        x0: [0.5]
        states: [x]
        inputs: [u]
        u_max: 1.0
        next: [0.5 * x + u]
        lipschitz: estimated
        noise_variance: {literal: 1.0e-3, eta_squared: 1.0e-3}
        lipschitz_region: {low: [-1.0], high: [1.0]}
    """))
    searchpath = f"hydra.searchpath=[file://{tmp_path}]"
    assert "mine" in group_options("system", [tmp_path])
    with pytest.raises(ParameterError, match=r"^system = 'mine'"):
        check_group_choices(["system=mine"])
    check_group_choices([searchpath, "system=mine"])
    cfg = config.parse(compose_raw(searchpath, "system=mine"))
    assert cfg.lipschitz == "estimated" and cfg.system.declaration["next"] == ["0.5 * x + u"]
    assert locate_class("pipeline.systems.Unicycle") is Unicycle
