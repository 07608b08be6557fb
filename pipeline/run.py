"""Hydra entry point: ``python -m pipeline.run [overrides]``.

Thin on purpose: compose and validate the config, call the task, hand results to the sinks.
Bad input exits with status 2 and one line on stderr naming the field and the allowed range.

Every job is keyed by a hash of its resolved config (:mod:`pipeline.tasks.jobstore`): a job whose
output dir already holds its complete results is skipped (``force=true`` recomputes), so a
sweep re-run with the same ``hydra.sweep.dir`` resumes. Inside a multirun a job's failure
stays local: an invalid value or a raising solver is recorded in the job's ``runs.parquet``
(``status``, ``error``) and the sweep goes on.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from pathlib import Path
from typing import Any, cast

import hydra
import pandas as pd
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig, OmegaConf

from pipeline import config, trust
from pipeline.compose import CONF_DIR, check_group_choices, load_group, search_dirs
from pipeline.config import flatten
from pipeline.errors import ParameterError
from pipeline.region import grow_region, grown_line
from pipeline.sinks.atomic import write_text
from pipeline.sinks.parquet import (
    MIN_WIDTH_SCHEMA,
    PROBES_TABLE_SCHEMA,
    SUMMARY_SCHEMA,
    TUBE_SCHEMA,
    WIDTH_SCHEMA,
    runs_schema,
    write_table,
)
from pipeline.sinks.rerun import log_min_width
from pipeline.tasks import jobstore, shards
from pipeline.tasks.certification import certificate_markdown, certificate_table
from pipeline.tasks.closed_loop import run_closed_loop
from pipeline.tasks.min_width import run_min_width
from pipeline.tasks.outputs import growth_hint, write_mpc_run
from pipeline.tasks.tube_comparison import compare

__all__ = ["cli", "flatten", "main", "run_mpc", "run_tubes"]


def _fail(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def run_tubes(cfg: config.RunConfig, out_dir: Path) -> list[Path]:
    """The tube comparison: Parquet tables, a figure and a short printed table."""
    # matplotlib is imported only by the experiments that draw (0.35 s of every run's start)
    from pipeline.report.plots import plot_tube_comparison

    result = compare(cfg)
    written = [
        write_table(result.summary, out_dir / "summary.parquet", SUMMARY_SCHEMA),
        write_table(result.curves, out_dir / "tubes.parquet", TUBE_SCHEMA),
        write_table(result.widths, out_dir / "widths.parquet", WIDTH_SCHEMA),
        plot_tube_comparison(result.curves, result.widths, out_dir / "tubes.png",
                             cfg.tubes_settings.reference_width),
    ]
    print(f"{cfg.system.name}: T = {cfg.T}, δ = {cfg.delta:g}, {result.noise} "
          f"[{result.noise_source}], L = {result.L:.6g} [{result.lipschitz_source}]; every "
          f"row in the {result.summary['norm'].iloc[0]} norm (σ = {result.sigma:.4g})")
    table = result.summary.assign(
        level=result.summary["trajectory_level"].map({True: "all t", False: "each t"}),
        miss_rate=[f"{1 - c:.2e} [{1 - hi:.1e}, {1 - lo:.1e}]" for c, lo, hi in
                   zip(result.summary["coverage_all_t"].where(
                       result.summary["trajectory_level"], result.summary["coverage_worst_t"]),
                       result.summary["coverage_ci_low"], result.summary["coverage_ci_high"],
                       strict=True)],
    )[["bound", "level", "guaranteed", "r_T", "width", "eps", "dt", "miss_rate",
       "coverage_verdict"]]
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    hint = growth_hint(result.L, cfg.bound.name)
    if hint:
        print(hint)
    print(f"miss_rate: fraction (95% interval) of {result.summary['check_samples'].iloc[0]} "
          f"independent stabiliser-only (u = 0) rollouts that left the tube (at any t for "
          f"'all t', at the worst t for 'each t'); the guarantee asks for at most δ = "
          f"{cfg.delta:g}")
    for path in written:
        print(f"wrote {path}")
    return written


def run_certify(cfg: config.RunConfig, out_dir: Path) -> list[Path]:
    """The certificate task: one table of the certified constants, printed and written."""
    table = certificate_table(cfg)
    print(f"{cfg.system.name}: certified constants (lipschitz: certified on "
          f"system.lipschitz_region; bound=liu_certified on its box)")
    for _, row in table.iterrows():
        if isinstance(row.get("refused"), str):
            print(f"  {row['constant']}: refused: {row['refused']}")
            continue
        print(f"  {row['constant']}: {row['certified']:.9g} (sampled {row['sampled']:.9g}, "
              f"gap {row['gap']:.2g}{'' if row['converged'] else ', budget spent'}; "
              f"{int(row['sub_boxes'])} sub-boxes, {row['seconds']:.1f} s)")
        print(f"    region: {row['region']}")
        print(f"    largest bound on: {row['worst_sub_box']}")
    text = certificate_markdown(table)
    settings = cfg.certify
    if settings is not None and settings.grow:
        kappa = max(cfg.bound.options["metric"].conditions)
        grown = grow_region(cfg.system.build(), cfg.system.x0, cfg.T, settings.target,
                            kappa, settings=cfg.bound.options.get("certificate"), seed=cfg.seed)
        text += "\n" + grown_line(grown, settings.target) + "\n"
        print(grown_line(grown, settings.target))
    path = write_text(out_dir / "certificate.md", text)
    print(f"wrote {path}")
    return [path]


def run_mpc(cfg: config.RunConfig, raw: dict, out_dir: Path,
            job: dict[str, str] | None = None) -> list[Path]:
    """One closed-loop MPC run: runs.parquet, steps.parquet, recording.rrd and a summary.

    A shard of a split Monte Carlo (``sim.shards > 1``) writes its trajectories' outcomes
    instead; the multirun merges them at its end (:mod:`pipeline.tasks.shards`).
    """
    if cfg.shards > 1:
        written = shards.run_shard(cfg, raw, out_dir, job or {})
        print(f"shard {cfg.shard} of {cfg.shards} (trajectories {cfg.shard_indices.start}.."
              f"{cfg.shard_indices.stop - 1}): wrote {written[-1]}; the multirun merges the "
              "shards at its end (or: python -m pipeline.sweep --merge-shards SWEEP_DIR)")
        return written
    result = run_closed_loop(cfg, flatten(raw), progress=True)
    return write_mpc_run(cfg, result, job or {}, out_dir)


def run_narrowest(cfg: config.RunConfig, raw: dict, out_dir: Path) -> list[Path]:
    """The narrowest-gap experiment: probes, the result table, Fig. 1(d) and its recording."""
    from pipeline.report import min_width as min_width_figure

    start = time.perf_counter()
    # a bound of the user's conf dir (hydra.searchpath) is read from there
    user_dirs = search_dirs([f"hydra.searchpath=[{','.join(HydraConfig.get().searchpath)}]"])
    settings = cfg.min_width_settings
    bounds_raw = {name: load_group("bound", name, user_dirs) for name in settings.bounds}
    results, probes = run_min_width(cfg, raw, bounds_raw, out_dir)
    reference = cfg.closed_loop_scenario.d_min  # the scenario's own gap (the paper's 1.04)
    layout = raw["scenario"].get("layout") or {}
    written = [write_table(results, out_dir / "min_width.parquet", MIN_WIDTH_SCHEMA),
               write_table(probes.drop(columns="fresh"), out_dir / "probes.parquet",
                           PROBES_TABLE_SCHEMA),
               min_width_figure.plot(results, probes, out_dir / "min_width.png",
                                     reference=reference, layout=layout),
               log_min_width(results, probes, out_dir / "min_width.rrd",
                             name=f"min_width {cfg.closed_loop_scenario.name}",
                             reference=reference)]
    written.append(write_text(out_dir / "min_width.md",
                              min_width_figure.markdown(results, reference)))
    if settings.table:
        write_table(results, settings.table, MIN_WIDTH_SCHEMA)
        print(f"wrote {settings.table}")
    for path in written:
        print(f"wrote {path}")
    fresh = int(probes["fresh"].sum())
    print(f"{len(results)} bisections, {len(probes)} probes ({fresh} run now, "
          f"{len(probes) - fresh} read back from {out_dir / 'probes'}): "
          f"{time.perf_counter() - start:.1f} s")
    print(results.to_string(index=False))
    return written


def _failure_row(out_dir: Path, raw: dict, job: dict[str, str], status: str,
                 message: str) -> Path:
    """A failed job's row in runs.parquet: what was asked for, the status and the message."""
    def pick(*keys):
        node = raw
        for key in keys:
            node = node.get(key) if isinstance(node, dict) else None
        return node

    row = {"system": pick("system", "name"), "scenario": pick("scenario", "name"),
           "bound": pick("bound", "name"), "controller": pick("sim", "controller"),
           "delta": pick("delta"), "seed": pick("seed"), "d_min": pick("scenario", "d_min"),
           "status": status, "error": message, **job}
    row["delta"] = row["delta"] if isinstance(row["delta"], int | float) else None
    row["d_min"] = row["d_min"] if isinstance(row["d_min"], int | float) else None
    row["seed"] = row["seed"] if isinstance(row["seed"], int) else None
    row.update({f"cfg.{k}": json.dumps(v, default=str) for k, v in flatten(raw).items()})
    frame = pd.DataFrame([row])
    return write_table(frame, out_dir / "runs.parquet", runs_schema(frame), allow_missing=True)


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="config")
def main(cfg: DictConfig) -> None:
    """Validate the composed config and run its task (skipped if its results are complete)."""
    hydra_cfg = HydraConfig.get()
    out_dir = Path(hydra_cfg.runtime.output_dir)
    multirun = hydra_cfg.mode == RunMode.MULTIRUN
    raw = cast(dict[str, Any], OmegaConf.to_container(cfg, resolve=True))  # a mapping config
    key = jobstore.config_hash(raw)
    if not raw.get("force") and jobstore.is_complete(out_dir, key):
        print(f"skip: {out_dir} holds the complete results of this config (hash {key}); "
              "force=true recomputes")
        return
    jobstore.clear(out_dir)  # from here until the marker is written, the job is incomplete
    job = {"config_hash": key, "overrides": hydra_cfg.job.override_dirname}
    try:
        run_cfg = config.parse(raw)
        if run_cfg.task == "tubes":
            written = run_tubes(run_cfg, out_dir)
        elif run_cfg.task == "certify":
            written = run_certify(run_cfg, out_dir)
        elif run_cfg.task == "min_width":
            written = run_narrowest(run_cfg, raw, out_dir)
        else:
            written = run_mpc(run_cfg, raw, out_dir, job)
    except ParameterError as exc:
        if not multirun:
            _fail(str(exc))
        # an invalid value fails the same way every time: recorded as complete
        path = _failure_row(out_dir, raw, job, "invalid_config", str(exc))
        jobstore.mark_complete(out_dir, key, [path], "invalid_config", str(exc))
        print(f"error: {exc} (recorded in {path}; the sweep goes on)", file=sys.stderr)
        return
    except Exception as exc:  # a sweep job's failure must stay local
        if not multirun:
            raise
        message = f"{type(exc).__name__}: {exc}"
        path = _failure_row(out_dir, raw, job, "error", message)  # no marker: retried
        traceback.print_exc()
        print(f"error: {message} (recorded in {path}; the sweep goes on)", file=sys.stderr)
        return
    jobstore.mark_complete(out_dir, key, written)


def cli() -> None:
    """Console entry point: ``erosion-mpc [overrides]``, the same as ``python -m pipeline.run``.

    As under ``python -m``, the working directory is importable, so a ``_target_`` class or a
    ``plugins`` module of the user's next to their configs is found.
    """
    if "" not in sys.path and os.getcwd() not in sys.path:
        sys.path.insert(0, os.getcwd())
    try:
        check_group_choices(sys.argv[1:])
        # before Hydra instantiates anything a config file names (pipeline/trust.py)
        trust.check(sys.argv[1:])
    except ParameterError as error:
        _fail(str(error))
    main()


if __name__ == "__main__":
    cli()
