"""Systems by name: ``build(name, **params)`` returns a :class:`System`."""

from __future__ import annotations

import inspect
from typing import Any

from pipeline.errors import ParameterError
from pipeline.systems.base import ErrorModel, PathConstraints, System, wrap_angle
from pipeline.systems.linear import Linear
from pipeline.systems.quadrotor import PlanarQuadrotor
from pipeline.systems.unicycle import Unicycle
from pipeline.systems.unicycle_lookahead import UnicycleLookahead

__all__ = ["SYSTEMS", "ErrorModel", "Linear", "PathConstraints", "PlanarQuadrotor", "System",
           "Unicycle", "UnicycleLookahead", "build", "wrap_angle"]

SYSTEMS: dict[str, type[System]] = {
    "linear": Linear,
    "quadrotor": PlanarQuadrotor,
    "unicycle": Unicycle,
    "unicycle_lookahead": UnicycleLookahead,
}


def build(name: str, **params: Any) -> System:
    """Construct the system ``name`` from its parameters (as found in ``conf/system``)."""
    if name not in SYSTEMS:
        raise ParameterError("system", name, f"one of {', '.join(sorted(SYSTEMS))}")
    cls = SYSTEMS[name]
    accepted = inspect.signature(cls).parameters
    for key in params:
        if key not in accepted:
            raise ParameterError(f"system.{key}", params[key],
                                 f"a parameter of {name}: {', '.join(accepted)}")
    for key, parameter in accepted.items():
        if parameter.default is inspect.Parameter.empty and key not in params:
            raise ParameterError(f"system.{key}", None, f"a value (required by {name})")
    return cls(**params)
