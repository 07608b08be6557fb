"""A Monte Carlo split into shards: each shard one job of a multirun, merged into one run.

``sim.shards=K 'sim.shard=range(0,K)'`` turns one Monte Carlo of ``sim.n_trajectories``
into K jobs on any Hydra launcher (joblib, submitit/Slurm, Ray). Shard k runs the contiguous
block of trajectories ``[k N / K, (k + 1) N / K)``, each with the seed and index it has in
the whole run (child i of ``SeedSequence(seed)``), and writes their outcomes
(``shard.pkl``, with ``shard.json`` saying which run and shard it belongs to) plus the job
marker, so a killed or resubmitted sweep redoes only the missing shards.

When every shard of a run is there, :func:`merge_sweep` (the multirun's end, or
``python -m pipeline.sweep --merge-shards SWEEP_DIR``) tabulates their outcomes with the
same code as a single run (:func:`pipeline.tasks.closed_loop.tabulate`) into
``SWEEP_DIR/merged/<overrides>/``: the trajectories table is then row for row the one a
single run of the same seed writes (every column but the measured solve times; tested), and
the merged run carries the single run's config hash.

``shard.pkl`` is a pickle of this code's outcome objects: an intermediate of one code
version (the job keys include it), not an exchange format; the merged Parquet tables are.
"""

from __future__ import annotations

import copy
import json
import pickle
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline import config
from pipeline.config import RunConfig
from pipeline.sinks.atomic import replace_atomically, write_text
from pipeline.tasks import jobstore
from pipeline.tasks.closed_loop import MPCRun, set_up, simulate, tabulate
from pipeline.tasks.outputs import write_mpc_run

__all__ = ["HEADER", "OUTCOMES", "ShardGroup", "find_shards", "merge_group", "merge_sweep",
           "run_shard", "unsharded"]

#: A shard job's files: which run and shard (JSON), and its trajectories' outcomes (pickle).
HEADER, OUTCOMES = "shard.json", "shard.pkl"


def unsharded(raw: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved config of the whole run a shard belongs to (``sim.shards = 1``)."""
    whole = copy.deepcopy(dict(raw))
    whole["sim"] = {**whole["sim"], "shards": 1, "shard": 0}
    return whole


def _group_name(overrides: str) -> str:
    """The merged run's directory name: the job's overrides without ``sim.shard``."""
    kept = [item for item in overrides.split(",") if item and
            not item.startswith("sim.shard=")]
    name = ",".join(kept) or "run"
    return re.sub(r"[^\w.,=+\-]", "_", name)[:200]


def run_shard(cfg: RunConfig, raw: Mapping[str, Any], out_dir: Path,
              job: Mapping[str, str]) -> list[Path]:
    """Run this job's shard and write its outcomes; returns the files written."""
    whole = unsharded(raw)
    header = {"run_key": jobstore.config_hash(whole), "shard": cfg.shard, "shards": cfg.shards,
              "n_trajectories": cfg.n_trajectories, "group": _group_name(job.get("overrides", "")),
              "config_hash": job.get("config_hash", "")}
    setup = set_up(cfg, {})
    # a set-up that fails fails the same way in every shard: the merge reports it once
    outcomes = None if isinstance(setup, MPCRun) else simulate(cfg, setup, progress=True)
    path = replace_atomically(out_dir / OUTCOMES, lambda tmp: tmp.write_bytes(
        pickle.dumps({"raw": whole, "outcomes": outcomes}, protocol=pickle.HIGHEST_PROTOCOL)))
    return [path, write_text(out_dir / HEADER, json.dumps(header, indent=1))]


@dataclass(frozen=True)
class ShardGroup:
    """The shard jobs of one run below a sweep directory."""

    #: Config hash of the whole run (what a single run of it is keyed by).
    run_key: str
    #: Directory name of the merged run.
    name: str
    shards: int
    #: shard -> its job directory (complete jobs only).
    jobs: dict[int, Path]

    @property
    def missing(self) -> list[int]:
        """Shards without a complete job."""
        return [k for k in range(self.shards) if k not in self.jobs]


def find_shards(sweep_dir: str | Path) -> list[ShardGroup]:
    """Every run whose shards are jobs below ``sweep_dir`` (complete jobs only)."""
    groups: dict[str, ShardGroup] = {}
    for header_path in sorted(Path(sweep_dir).glob(f"*/{HEADER}")):
        job_dir = header_path.parent
        header = json.loads(header_path.read_text())
        marker = jobstore.read_marker(job_dir)
        if not marker or not jobstore.is_complete(job_dir, marker["config_hash"]):
            continue  # killed mid-write: that shard is missing
        group = groups.setdefault(header["run_key"], ShardGroup(
            header["run_key"], header["group"], int(header["shards"]), {}))
        group.jobs[int(header["shard"])] = job_dir
    return list(groups.values())


def merge_group(group: ShardGroup, out_dir: Path) -> list[Path]:
    """Tabulate a complete group's outcomes as one run into ``out_dir`` (its files)."""
    if group.missing:
        raise ValueError(f"run {group.name}: shards {group.missing} of {group.shards} are "
                         "missing (re-run the sweep with the same hydra.sweep.dir)")
    payloads = [pickle.loads((group.jobs[shard] / OUTCOMES).read_bytes())
                for shard in range(group.shards)]
    whole = payloads[0]["raw"]
    # a set-up failure (no outcomes) is the same in every shard: tabulate reports it
    outcomes = [o for payload in payloads for o in payload["outcomes"] or []]
    cfg = config.parse(whole)
    result = tabulate(cfg, config.flatten(whole), outcomes)
    job = {"config_hash": group.run_key, "overrides": group.name}
    written = write_mpc_run(cfg, result, job, out_dir)
    jobstore.mark_complete(out_dir, group.run_key, written)
    return written


def merge_sweep(sweep_dir: str | Path) -> list[tuple[ShardGroup, list[Path] | str]]:
    """Merge every run of the sweep whose shards are all complete.

    Returns, per run, the merged files or why it was not merged. A run merged before (same
    key, files intact) is not merged again.
    """
    results: list[tuple[ShardGroup, list[Path] | str]] = []
    for group in find_shards(sweep_dir):
        out_dir = Path(sweep_dir) / "merged" / group.name
        if group.missing:
            results.append((group, f"shards {group.missing} of {group.shards} missing: re-run "
                                   "the sweep with the same hydra.sweep.dir to finish them"))
        elif jobstore.is_complete(out_dir, group.run_key):
            results.append((group, f"already merged in {out_dir}"))
        else:
            jobstore.clear(out_dir)
            results.append((group, merge_group(group, out_dir)))
    return results

