"""The one composition helper: Hydra composes the packaged configs into a :class:`RunConfig`.

The configs live in ``conf/`` of the checkout and ship inside the package as ``pipeline.conf``
(``pyproject.toml`` maps the one to the other), so an installed erosion-mpc finds them wherever
it runs. A user's own conf dir joins them through Hydra's search path
(``hydra.searchpath=[file:///path/to/conf]``, or ``pkg://their_package.conf``): its systems,
scenarios, bounds and experiments are options of the same groups. The entry point, the
bench, the reports and the tests all compose through here::

    from pipeline.compose import load
    cfg = load("scenario=unicycle_gap", "delta=1e-5")
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path
from typing import Any, cast

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from pipeline import config
from pipeline.errors import ParameterError

__all__ = ["CONF_DIR", "GROUPS", "check_group_choices", "compose_raw", "group_options", "load",
           "load_group", "search_dirs"]

#: The packaged config directory (a real directory: Hydra reads it by path).
def _conf_dir() -> Path:
    spec = importlib.util.find_spec("pipeline.conf")
    if spec is None or spec.origin is None:
        raise ImportError("pipeline.conf is not installed (the packaged configs)")
    return Path(spec.origin).parent


CONF_DIR = _conf_dir()
#: Config groups a command line picks an option of (``system=quadrotor``).
GROUPS = ("system", "noise", "bound", "mpc", "experiment", "scenario")


def search_dirs(overrides: list[str]) -> list[Path]:
    """The conf dirs a ``hydra.searchpath=[...]`` override adds (``file://`` and ``pkg://``).

    Raises
    ------
    ParameterError
        For an entry that is neither, or a ``pkg://`` package that does not import.
    """
    dirs = []
    for arg in overrides:
        key, sep, value = arg.partition("=")
        if not sep or key.lstrip("+") != "hydra.searchpath":
            continue
        for entry in filter(None, (e.strip(" '\"") for e in value.strip("[]").split(","))):
            scheme, _, where = entry.partition("://")
            if scheme == "file":
                dirs.append(Path(where))
            elif scheme == "pkg":
                spec = importlib.util.find_spec(where) if re.fullmatch(
                    r"[A-Za-z_][\w.]*", where) else None
                if spec is None or spec.submodule_search_locations is None:
                    raise ParameterError("hydra.searchpath", entry,
                                         "pkg://PACKAGE with an importable package")
                dirs.extend(Path(p) for p in spec.submodule_search_locations)
            else:
                raise ParameterError("hydra.searchpath", entry,
                                     "file:///absolute/dir or pkg://package.conf entries")
    return dirs


def group_options(group: str, extra_dirs: list[Path] | tuple[Path, ...] = ()) -> list[str]:
    """The options of a config group (``system`` -> ``["linear", "quadrotor", ...]``), the
    packaged ones and those of ``extra_dirs`` (a user's conf dirs)."""
    return sorted({p.stem for d in (CONF_DIR, *extra_dirs) for p in (d / group).glob("*.yaml")})


def check_group_choices(argv: list[str]) -> None:
    """Reject an unknown config-group option (``system=foo``) in one line, before Hydra.

    Hydra's own message for this spans many lines; sweep values (``bound=liu,kohler``) are
    checked one by one; sweep functions such as ``choice(...)`` are left to Hydra. The options
    of the conf dirs on ``hydra.searchpath`` count.

    Raises
    ------
    ParameterError
        Naming the group and its options.
    """
    extra = search_dirs(argv)
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep or key.lstrip("+") not in GROUPS or "(" in value:
            continue
        group = key.lstrip("+")
        options = group_options(group, extra)
        for choice in value.split(","):
            if choice not in options:
                raise ParameterError(group, choice, f"one of {', '.join(options)}")


def compose_raw(*overrides: str) -> dict[str, Any]:
    """The resolved config of ``overrides`` as plain data (what :func:`config.parse` takes)."""
    check_group_choices(list(overrides))
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        composed = compose(config_name="config", overrides=list(overrides))
    return cast(dict[str, Any], OmegaConf.to_container(composed, resolve=True))


def load(*overrides: str) -> config.RunConfig:
    """The validated :class:`~pipeline.config.RunConfig` of ``overrides``.

    Raises
    ------
    ParameterError
        On the first invalid value.
    """
    return config.parse(compose_raw(*overrides))


def load_group(group: str, option: str,
               extra_dirs: list[Path] | tuple[Path, ...] = ()) -> dict[str, Any]:
    """One option file of a config group as plain data (e.g. ``("system", "unicycle")``),
    the packaged one first, then the user's conf dirs ``extra_dirs`` (Hydra's order: the
    primary config dir, then ``hydra.searchpath`` in list order)."""
    for directory in (CONF_DIR, *extra_dirs):
        path = directory / group / f"{option}.yaml"
        if path.is_file():
            return cast(dict[str, Any], OmegaConf.to_container(OmegaConf.load(path)))
    raise ParameterError(group, option, f"one of {', '.join(group_options(group, extra_dirs))}")
