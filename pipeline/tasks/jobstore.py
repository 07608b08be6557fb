"""Completed jobs, keyed by a hash of their resolved config: what makes a sweep resumable.

A job's output directory holds ``done.json`` once every result file is written::

    {"config_hash": "3f2a...", "status": "ok", "message": "",
     "files": {"runs.parquet": "<sha256>", "steps.parquet": "<sha256>", ...}}

The key covers the resolved config (seed included) and the code that computes the results:
the source of the ``pipeline`` package and the versions of the numerical packages. Results
of other code are never reused, even from a tree with uncommitted changes. The marker is
written last and atomically, so a job killed at any moment leaves either a complete,
verifiable set of files or no marker at all. Re-running a sweep skips a job only if
its marker names the same config hash and every listed file still has its recorded SHA-256:
a truncated or tampered file is detected and the job recomputed, never trusted.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from pipeline.provenance import code_version
from pipeline.sinks.atomic import write_text

__all__ = ["MARKER", "clear", "config_hash", "is_complete", "mark_complete",
           "read_marker"]

MARKER = "done.json"
#: Keys that steer the job machinery, not the result (excluded from the hash).
_NOT_HASHED = ("force",)


def config_hash(raw: Mapping[str, Any], code: str | None = None) -> str:
    """SHA-256 (first 16 hex digits) of the resolved config and the code version."""
    kept = {k: v for k, v in raw.items() if k not in _NOT_HASHED}
    text = json.dumps({"config": kept, "code": code if code is not None else code_version()},
                      sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_marker(out_dir: str | Path) -> dict | None:
    """The job's marker, or None if there is none or it is unreadable."""
    try:
        return json.loads((Path(out_dir) / MARKER).read_text())
    except (OSError, ValueError):
        return None


def is_complete(out_dir: str | Path, key: str) -> bool:
    """Whether ``out_dir`` holds the complete, unaltered results of the config ``key``."""
    marker = read_marker(out_dir)
    if not marker or marker.get("config_hash") != key or not marker.get("files"):
        return False
    for name, digest in marker["files"].items():
        path = Path(out_dir) / name
        if not path.is_file() or _sha256(path) != digest:
            return False
    return True


def clear(out_dir: str | Path) -> None:
    """Remove the marker (before a job starts writing: a crash then leaves none)."""
    (Path(out_dir) / MARKER).unlink(missing_ok=True)


def mark_complete(out_dir: str | Path, key: str, files: Iterable[str | Path],
                  status: str = "ok", message: str = "") -> Path:
    """Record that the job of config ``key`` wrote ``files`` (atomically, last)."""
    out_dir = Path(out_dir)
    marker = {"config_hash": key, "status": status, "message": message,
              "files": {Path(f).name: _sha256(out_dir / Path(f).name) for f in files}}
    return write_text(out_dir / MARKER, json.dumps(marker, indent=1))
