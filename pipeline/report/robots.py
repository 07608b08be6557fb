"""The ordinary robots' table (docs/robots.md): one row per robot scenario.

``python -m pipeline.report.robots RUNS_DIR [--out FILE] [--only NAME ...]`` reads, for each
robot of :data:`ROBOTS` (or those named by ``--only``), the noise-free closed loop
``RUNS_DIR/<robot>_nominal`` and the Monte Carlo ``RUNS_DIR/<robot>_mpc`` (``make robots``
runs both), and computes the rest itself: the metric's certificate and the tube comparison
at the scenario's δ, T and noise, whose ``empirical`` row is the (1 - δ) quantile of
max_t ‖X_t - x_t‖_M over stabiliser-only rollouts. Each row is also kept in a JSON file
beside the table (``--out`` with ``.json``), so that ``--only`` recomputes the named robots
and keeps the other rows as they were measured (a quadrotor's Monte Carlo takes most of an
hour).

The certificate is made once and timed: ``--certify`` (the first step of ``make robots``)
certifies each named robot's metric afresh into a store of its own,
``RUNS_DIR/<robot>_certificate`` (so that nothing cached is timed), and writes its time
there; the closed loops then read their metric from that store (``bound.metric.cache``),
and the table takes the time from it. Without such a store, or when its certificate is not
the one the scenario asks for (a new file appears in it), the table certifies afresh and
times that.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import contextlib
import dataclasses
import json
import multiprocessing
import os
import platform
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from pipeline.assemble import build_model
from pipeline.compose import load
from pipeline.provenance import processor
from pipeline.sim.threads import one_blas_thread
from pipeline.sinks.atomic import write_text
from pipeline.tasks.certification import describe_box
from pipeline.tasks.tube_comparison import compare

__all__ = ["ROBOTS", "RobotRow", "certificate_store", "certify_robot", "certify_robots",
           "load_rows", "machine", "main", "robot_row", "robots_markdown"]

#: name -> the scenario that runs it
ROBOTS: dict[str, str] = {
    "cartpole": "cartpole_certified",
    "cartpole_ledge": "cartpole_ledge",
    "quadrotor3d": "quadrotor3d_gap",
    "two_link_arm": "two_link_arm_reach",
    "bicycle": "bicycle_overtake",
}


@dataclass(frozen=True)
class RobotRow:
    """One robot's certificate, tube and closed loops."""

    robot: str
    scenario: str
    L_M: float
    condition: float
    region: str
    r_T: float
    """the certified tube's radius at T, in the metric"""
    quantile: float
    """the (1 - δ) quantile of max_t ‖X_t - x_t‖_M over stabiliser-only rollouts"""
    seconds: float
    """building the model, the metric certified afresh"""
    feasible: bool
    every_step: bool
    fallbacks: int
    safe: int
    n: int
    safety_ci: tuple[float, float]
    held: int
    shaped_r_T: float | None = None
    """``bound=shaped_certified``'s radius at T: the same certificate, the shaped tube (None:
    a row kept from before it was computed)"""
    shaped_verdict: str | None = None
    """its coverage check by the stabiliser-only rollouts"""
    certified_at_once: int = 1
    """how many certificates ``--certify`` ran at a time when this one was timed (one core
    each)"""


#: the time of a store's certificate, beside its ``.npz`` files
_TIMING = "certificate.json"


def certificate_store(runs: Path, name: str) -> Path:
    """Where ``--certify`` keeps robot ``name``'s certificate and its time."""
    return runs / f"{name}_certificate"


def certify_robot(name: str, scenario: str, runs: Path, extra: tuple[str, ...] = (),
                  at_once: int = 1) -> float:
    """Certify robot ``name``'s metric afresh into :func:`certificate_store` and time it.

    The store is emptied first, so that nothing cached is timed; the closed loops then read
    their metric from it (``bound.metric.cache=<store>``). ``at_once``: how many
    certificates were run at a time (kept beside the time). Returns the seconds.
    """
    store = certificate_store(runs, name)
    shutil.rmtree(store, ignore_errors=True)
    store.mkdir(parents=True)
    cfg = load(f"scenario={scenario}", *extra, f"bound.metric.cache={store}")
    start = time.perf_counter()
    build_model(cfg)
    seconds = time.perf_counter() - start
    write_text(store / _TIMING, json.dumps({"scenario": scenario, "extra": list(extra),
                                            "seconds": seconds, "at_once": at_once,
                                            "machine": machine()}) + "\n")
    return seconds


def certify_robots(robots: dict[str, str], runs: Path, jobs: int = 1,
                   order: dict[str, float] | None = None, extra: tuple[str, ...] = ()
                   ) -> dict[str, float]:
    """:func:`certify_robot` for each robot (name -> scenario), ``jobs`` at a time.

    Each runs in a process of one BLAS thread (a certificate keeps one core busy), the
    longest first by ``order`` (seconds from an earlier table; unknown ones last), so that
    the longest does not start last. Returns the seconds by name, each also written into its
    store with how many ran at a time (``jobs``, or fewer robots)."""
    longest_first = sorted(robots, key=lambda name: -(order or {}).get(name, 0.0))
    jobs = min(jobs, len(robots))
    if jobs <= 1:
        return {name: certify_robot(name, robots[name], runs, extra) for name in longest_first}
    context = multiprocessing.get_context("spawn")  # no forked solver or BLAS state
    with concurrent.futures.ProcessPoolExecutor(jobs, mp_context=context,
                                                initializer=one_blas_thread) as pool:
        futures = {name: pool.submit(certify_robot, name, robots[name], runs, extra, jobs)
                   for name in longest_first}
        return {name: future.result() for name, future in futures.items()}


def _stored_seconds(store: Path, scenario: str, extra: tuple[str, ...]
                    ) -> tuple[float, int] | None:
    """The time ``--certify`` wrote into ``store`` for this scenario, and how many
    certificates it ran at a time; or None."""
    path = store / _TIMING
    if not path.is_file():
        return None
    timing = json.loads(path.read_text())
    if timing.get("scenario") != scenario or timing.get("extra") != list(extra):
        return None
    return float(timing["seconds"]), int(timing.get("at_once", 1))


def robot_row(name: str, scenario: str, runs: Path, extra: tuple[str, ...] = ()) -> RobotRow:
    """One robot's row: its certificate (timed), tube against the quantile, and runs
    (``extra``: overrides for the certificate and the tubes, e.g. a faster synthesis).

    The certificate is read from the robot's :func:`certificate_store` with the time
    ``--certify`` measured, or, without one (or when the store does not hold the
    certificate the scenario asks for), made afresh into a temporary store and timed here.
    """
    kept = certificate_store(runs, name)
    stored = _stored_seconds(kept, scenario, extra)
    # the kept store, or (nothing timed there) a temporary one to certify into afresh
    with (contextlib.nullcontext(str(kept)) if stored is not None
          else tempfile.TemporaryDirectory()) as where:
        store = Path(where)
        before = set(store.glob("*.npz"))
        overrides = (f"scenario={scenario}", *extra, f"bound.metric.cache={store}")
        cfg = load(*overrides)
        start = time.perf_counter()
        model = build_model(cfg)
        measured = time.perf_counter() - start
        # a new file: the store did not hold this certificate, which was made (and timed) now
        reused = set(store.glob("*.npz")) == before
        seconds, at_once = stored if stored is not None and reused else (measured, 1)
        tubes = compare(load(*overrides, "experiment=tubes")).summary.set_index("bound")
        # the same certificate (from the store) carrying the shaped tube
        shaped = compare(load(*overrides, "experiment=tubes", "bound=shaped_certified")
                         ).summary.set_index("bound").loc["shaped_certified"]
    nominal = pd.read_parquet(runs / f"{name}_nominal" / "runs.parquet").iloc[0]
    mc = pd.read_parquet(runs / f"{name}_mpc" / "runs.parquet").iloc[0]
    n = int(mc["n_trajectories"])
    return RobotRow(
        robot=name, scenario=scenario, L_M=float(model.L),
        condition=model.metric.condition if model.metric else float("nan"),
        region=describe_box(model.system.state_names, cfg.system.lipschitz_low,
                            cfg.system.lipschitz_high),
        r_T=float(tubes.loc[cfg.bound.name, "r_T"]),
        quantile=float(tubes.loc["empirical", "r_T"]), seconds=seconds,
        feasible=bool(nominal["feasible"]), every_step=bool(nominal["feasible_every_step"]),
        fallbacks=int(nominal["fallback_count"]),
        safe=round(float(mc["safety_rate"]) * n), n=n,
        safety_ci=(float(mc["safety_ci_low"]), float(mc["safety_ci_high"])),
        held=round(float(mc["coverage_rate"]) * n), shaped_r_T=float(shaped["r_T"]),
        shaped_verdict=str(shaped["coverage_verdict"]), certified_at_once=at_once)


def machine() -> str:
    """The machine the times come from: its cores and processor model."""
    return f"{os.cpu_count()} cores, {processor()}, {platform.system()}"


def robots_markdown(rows: list[RobotRow], where: str | None = None) -> str:
    """The table of :func:`robot_row` rows, and the machine its seconds come from."""
    lines = ["| robot (scenario) | certified L_M (cond M) | region | tube r_T / (1 − δ) "
             "quantile | certificate | noise-free MPC | safe | tube held | shaped_certified "
             "r_T / quantile |",
             "|---|---|---|---|---|---|---|---|---|"]
    for row in rows:
        nominal = ("feasible, solved at every step" if row.every_step else
                   f"feasible, {row.fallbacks} fallbacks" if row.feasible else
                   "no verified plan at t = 0")
        low, high = row.safety_ci
        lines.append(
            f"| {row.robot} (`{row.scenario}`) | {row.L_M:.6g} ({row.condition:.3g}) | "
            f"{row.region} | {row.r_T:.4g} / {row.quantile:.4g} = "
            f"{row.r_T / row.quantile:.2f} | {row.seconds:.0f} s"
            + (f" ({row.certified_at_once} at a time)" if row.certified_at_once > 1 else "")
            + f" | {nominal} | "
            f"{row.safe} / {row.n} [{low:.4f}, {high:.4f}] | {row.held} / {row.n} | "
            + ("not computed" if row.shaped_r_T is None else
               f"{row.shaped_r_T:.4g} / {row.quantile:.4g} = "
               f"{row.shaped_r_T / row.quantile:.2f} ({row.shaped_verdict})") + " |")
    lines += ["", "certificate: seconds to certify the metric afresh (fits, cuts and the "
              "certificates; make robots does it once, before the closed loops, which read "
              "it; \"k at a time\": k robots' certificates ran at once, one per core) on "
              "the machine that ran it "
              f"({where or machine()}); the quantile: of max_t ‖X_t − x_t‖_M over 20 000 "
              "stabiliser-only rollouts at the scenario's noise and horizon; safe: every "
              "obstacle and path constraint at every step, with its 95% interval; tube held "
              "and the closed loops: the scenario's bound (liu_certified); shaped_certified: "
              "the same certificate carrying the shaped tube, with its coverage check by "
              "the same rollouts (not run in closed loop here)."]
    return "\n".join(lines) + "\n"


def load_rows(path: Path) -> dict[str, RobotRow]:
    """The rows kept at ``path`` (JSON), by robot; none if it does not exist."""
    if not path.exists():
        return {}
    stored = json.loads(path.read_text())
    return {name: RobotRow(**{**row, "safety_ci": tuple(row["safety_ci"])})
            for name, row in stored.items()}


def main(argv: list[str] | None = None) -> None:
    """Print and write the robots' table from the runs of ``make robots``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", type=Path, help="the directory make robots ran into")
    parser.add_argument("--out", type=Path, default=Path("results/robots.md"))
    parser.add_argument("--only", nargs="+", choices=sorted(ROBOTS), metavar="NAME",
                        help="recompute these robots' rows and keep the others' "
                             f"(one of {', '.join(ROBOTS)})")
    parser.add_argument("--certify", action="store_true",
                        help="only certify the robots' metrics afresh (timed) into "
                             "RUNS/<robot>_certificate, for their closed loops to read")
    parser.add_argument("--jobs", type=int, default=1,
                        help="with --certify: how many certificates run at once (one core "
                             "each), the longest first by the table's kept times")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs: {args.jobs} certificates at once; it must be at least 1")
    store = args.out.with_suffix(".json")
    if args.certify:
        kept_seconds = {name: row.seconds for name, row in load_rows(store).items()}
        named = {name: ROBOTS[name] for name in args.only or ROBOTS}
        for name, seconds in certify_robots(named, args.runs, args.jobs, kept_seconds).items():
            print(f"{name}: certified in {seconds:.0f} s into "
                  f"{certificate_store(args.runs, name)}")
        return
    kept = load_rows(store) if args.only else {}
    missing = sorted(set(ROBOTS) - set(kept) - set(args.only or ROBOTS))
    if missing:
        parser.error(f"--only: no kept row for {', '.join(missing)} in {store}; run without "
                     "--only first")
    for name in args.only or ROBOTS:
        kept[name] = robot_row(name, ROBOTS[name], args.runs)
    rows = [kept[name] for name in ROBOTS]
    text = robots_markdown(rows)
    write_text(store, json.dumps({row.robot: dataclasses.asdict(row) for row in rows},
                                 indent=1) + "\n")
    print(text, end="")
    print(f"wrote {write_text(args.out, text)}")


if __name__ == "__main__":
    main()
