"""Where a result came from: git commit, package versions and the code's own hash."""

from __future__ import annotations

import functools
import hashlib
import json
import subprocess
from importlib import metadata
from pathlib import Path

__all__ = ["code_version", "git_commit", "package_versions", "processor"]

_PACKAGES = ("erosion-mpc", "numpy", "scipy", "cvxpy", "clarabel", "hydra-core", "pandas",
             "pyarrow", "rerun-sdk")


@functools.cache
def git_commit() -> str:
    """The checked-out commit (with ``-dirty`` if the tree has changes), or ``unknown``."""
    repo = Path(__file__).resolve().parent.parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True,
                                text=True, check=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=repo, capture_output=True, text=True, check=True,
                               timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return f"{commit}-dirty" if dirty else commit


@functools.cache
def package_versions() -> dict[str, str]:
    """Installed versions of the packages a result depends on."""
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


@functools.cache
def code_version(*parts: str) -> str:
    """Hash of the ``pipeline`` package's source files and the numerical packages' versions.

    ``parts`` narrows it to those modules or sub-packages (e.g. ``"metric.py"``,
    ``"systems"``): for a cache whose entries depend on them alone.
    """
    digest = hashlib.sha256(json.dumps(package_versions(), sort_keys=True).encode())
    root = Path(__file__).resolve().parent
    files = root.rglob("*.py") if not parts else (
        path for part in parts
        for path in ([root / part] if part.endswith(".py") else (root / part).rglob("*.py")))
    for path in sorted(files):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def processor() -> str:
    """The processor's model name (Linux's ``/proc/cpuinfo``), or ``"unknown"``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"
