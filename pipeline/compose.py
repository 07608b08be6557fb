"""The one composition helper: Hydra composes the packaged configs into a :class:`RunConfig`.

The configs ship inside the package (``pipeline/conf``, found with :mod:`importlib.resources`),
so an installed erosion-mpc finds them wherever it runs. The entry point, the bench, the reports
and the tests all compose through here::

    from pipeline.compose import load
    cfg = load("scenario=unicycle_gap", "delta=1e-5")
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from pipeline import config
from pipeline.errors import ParameterError

__all__ = ["CONF_DIR", "GROUPS", "check_group_choices", "compose_raw", "group_options", "load",
           "load_group"]

#: The packaged config directory (a real directory: Hydra reads it by path).
CONF_DIR = Path(str(resources.files("pipeline").joinpath("conf")))
#: Config groups a command line picks an option of (``system=quadrotor``).
GROUPS = ("system", "noise", "bound", "experiment", "scenario")


def group_options(group: str) -> list[str]:
    """The options of a config group (``system`` -> ``["linear", "quadrotor", "unicycle"]``)."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))


def check_group_choices(argv: list[str]) -> None:
    """Reject an unknown config-group option (``system=foo``) in one line, before Hydra.

    Hydra's own message for this spans many lines; sweep values (``bound=liu,kohler``) are
    checked one by one; sweep functions such as ``choice(...)`` are left to Hydra.

    Raises
    ------
    ParameterError
        Naming the group and its options.
    """
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key.lstrip("+") not in GROUPS or "(" in value:
            continue
        group = key.lstrip("+")
        options = group_options(group)
        for choice in value.split(","):
            if choice not in options:
                raise ParameterError(group, choice, f"one of {', '.join(options)}")


def compose_raw(*overrides: str) -> dict[str, Any]:
    """The resolved config of ``overrides`` as plain data (what :func:`config.parse` takes)."""
    check_group_choices(list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        composed = compose(config_name="config", overrides=list(overrides))
    return OmegaConf.to_container(composed, resolve=True)


def load(*overrides: str) -> config.RunConfig:
    """The validated :class:`~pipeline.config.RunConfig` of ``overrides``.

    Raises
    ------
    ParameterError
        On the first invalid value.
    """
    return config.parse(compose_raw(*overrides))


def load_group(group: str, option: str) -> dict[str, Any]:
    """One option file of a config group as plain data (e.g. ``("system", "unicycle")``)."""
    if option not in group_options(group):
        raise ParameterError(group, option, f"one of {', '.join(group_options(group))}")
    return OmegaConf.to_container(OmegaConf.load(CONF_DIR / group / f"{option}.yaml"))
