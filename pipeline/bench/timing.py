"""Benchmark of the MPC step and Monte Carlo throughput, measured side by side in one run.

``python -m pipeline.bench`` (``make bench``) times, on the same problems and in the same
process: (a) the CVXPY DPP reference (``mpc.backend=cvxpy``), (b) the direct Clarabel fast
path (``mpc.backend=direct``, the default) and (c) a CasADi Opti + IPOPT NMPC of the same
problem (:mod:`pipeline.bench.casadi_nmpc`, if casadi is installed). It writes
``results/bench/bench.json`` and ``bench.md``. ``--scaling`` instead measures the fast path's
step time against the horizon and the number of obstacles, and the Monte Carlo wall time
against N (``scaling.json``, ``scaling.md``).

Timings on a shared 2-core machine are noisy: every figure is a median over steps, and the
speed-ups are ratios of runs made one after the other in this process.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import resource
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import compose
from pipeline.assemble import Model, build_controller_factory, build_model
from pipeline.config import RunConfig
from pipeline.erosion import as_erosion
from pipeline.errors import ParameterError
from pipeline.mpc import SCHEMES, StepStatus, controller_class
from pipeline.provenance import git_commit, package_versions, processor
from pipeline.sim.montecarlo import TrajectoryJudge, run_trajectories
from pipeline.sim.rollout import closed_loop
from pipeline.sinks.atomic import write_text

__all__ = ["DECLARED", "DECLARED_KINDS", "SYSTEMS", "agreement", "agreement_markdown",
           "kinds_for", "load", "main", "make", "markdown", "monte_carlo", "run", "run_scaling",
           "time_controller"]

#: The benched scenarios: their overrides, and whether ``--quad-steps`` caps their length
#: (the quadrotor's 2000 steps are more than a timing needs).
SYSTEMS = {
    "unicycle": (("scenario=unicycle_gap",), False),
    "quadrotor": (("scenario=quadrotor_obstacle",), True),
}
#: The paper's systems declared in YAML (CasADi), benched on the same scenarios beside the
#: hand-written classes (numba kernels): declared name -> (hand-written name, overrides).
DECLARED = {
    "unicycle_declared": ("unicycle", ("scenario=unicycle_gap", "system=unicycle_declared")),
    "quadrotor_declared": ("quadrotor", ("scenario=quadrotor_obstacle",
                                         "system=quadrotor_declared")),
}
#: The fast paths the declared rows time (each beside the same path of the hand-written class).
DECLARED_KINDS = ("rti", "rti-daqp")


def load(*overrides: str) -> tuple[RunConfig, Model, np.ndarray]:
    """Config, model and tube radii of a scenario with overrides."""
    cfg = compose.load(*overrides)
    model = build_model(cfg)
    tube = model.tube
    if tube.weight is not None:  # the CasADi baseline and the tables assume disc erosion
        raise ParameterError("bound", cfg.bound.name, "a Euclidean bound (the bench compares "
                             "solvers on the disc erosion)")
    return cfg, model, tube.radii


#: The benched MPC variants: (mpc.backend, mpc.scheme) of each; "casadi" is the NMPC baseline.
#: The daqp ones (the condensed dense QP) need a quadratic cost: the quadrotor only.
KINDS = {"cvxpy": ("cvxpy", "scp"), "scp": ("direct", "scp"), "rti": ("direct", "rti"),
         "scp-daqp": ("daqp", "scp"), "rti-daqp": ("daqp", "rti"),
         "rti-acados": ("acados", "rti")}


def kinds_for(cfg) -> list[str]:
    """The variants that apply to a scenario's cost (and CasADi if installed, and acados,
    unverified and as ``mpc.backend=acados``, where it is unpacked and supports the
    scenario's terminal set)."""
    from pipeline.mpc import acados
    from pipeline.terminal import BallTerminal, HoverTerminal

    kinds = [k for k in KINDS if KINDS[k][0] != "daqp" or cfg.mpc_settings.cost.kind == "quadratic"]
    kinds += ["casadi"] if _has_casadi() else []
    terminal = cfg.closed_loop_scenario.terminal
    if acados.available() and isinstance(terminal, BallTerminal | HoverTerminal):
        kinds += ["acados", "acados-lean", "rti-acados"]
    return kinds


def _settings(kind: str, settings):
    backend, scheme = KINDS[kind]
    return replace(settings, backend=backend, scheme=scheme)


def make(kind: str, cfg, model, radii):
    """Controller ``kind``: "cvxpy" (the CVXPY reference, SCP), "scp" or "rti" (the direct
    Clarabel path with either scheme), "scp-daqp" or "rti-daqp" (the condensed dense QP) or
    "casadi" (the NMPC baseline)."""
    settings = cfg.mpc_settings.single_threaded()  # as in the Monte Carlo workers
    if kind == "acados":
        from pipeline.bench.acados_nmpc import AcadosNMPC

        # our rti controller of the same problem verifies each of acados's plans
        verifier = SCHEMES["rti"](model.system, cfg.closed_loop_scenario, radii,
                                  _settings("rti", settings))
        return AcadosNMPC(model.system, cfg.closed_loop_scenario, radii, settings, verifier)
    if kind == "acados-lean":
        from pipeline.bench.acados_lean import LeanAcadosNMPC

        verifier = SCHEMES["rti"](model.system, cfg.closed_loop_scenario, radii,
                                  _settings("rti", settings))
        return LeanAcadosNMPC(model.system, cfg.closed_loop_scenario, radii, settings,
                              verifier)
    if kind == "casadi":
        from pipeline.bench.casadi_nmpc import CasadiNMPC

        # IPOPT's 3000-iteration default ran for seconds per step near the unicycle's singular
        # goal; a user would cap it. Failures are counted in the table.
        return CasadiNMPC(model.system, cfg.closed_loop_scenario, radii, cfg.mpc_settings,
                          ipopt={"max_iter": 200})
    settings = _settings(kind, settings)
    return controller_class(settings)(model.system, cfg.closed_loop_scenario, radii, settings)


def time_controller(kind: str, cfg: RunConfig, model: Model, radii: np.ndarray,
                    steps: int) -> dict[str, Any]:
    """Noise-free closed loop of ``steps`` steps after a warm-up run of the same steps.

    The warm-up builds every problem the timed loop poses, as acados's solver is built
    before its loop: a shrinking horizon (the unicycle's, from t = 11) poses a problem of
    its own at each step, built once and kept across trajectories, as in the Monte Carlo's
    workers (a warm-up of 3 steps left 19 of the unicycle's 30 timed steps paying a build).
    """
    controller = make(kind, cfg, model, radii)
    start = cfg.closed_loop_scenario.start
    closed_loop(model.system, controller, None, start, steps, np.random.default_rng(0))
    acados = (getattr(controller, "acados", None) or getattr(controller, "problem", None)
              or controller)
    qp_log = getattr(acados, "qp_log", None)
    if qp_log is not None:
        qp_log.clear()  # the warm-up's solves are not timed
    if getattr(controller, "verified_steps", None) is not None:
        controller.verified_steps = 0  # nor are its plans counted
    begin = time.perf_counter()
    loop = closed_loop(model.system, controller, None, start, steps, np.random.default_rng(0))
    seconds = time.perf_counter() - begin
    wall = np.array([s.wall_time for s in loop.steps])
    solver = np.array([s.solve_time for s in loop.steps])
    clearance = cfg.closed_loop_scenario.min_clearance(loop.X[:, :2])
    return {
        "steps": steps,
        "step_ms_median": 1e3 * float(np.median(wall)),
        "step_ms_p90": 1e3 * float(np.percentile(wall, 90)),
        "solver_ms_median": 1e3 * float(np.median(solver)),
        "solver_share": float(solver.sum() / wall.sum()),
        "iterations_median": float(np.median([s.iterations for s in loop.steps])),
        "solve_ms_per_iteration": 1e3 * float(solver.sum() / max(
            1, sum(s.iterations for s in loop.steps))),
        "solved_steps": sum(s.status == StepStatus.SOLVED for s in loop.steps),
        # every plan ours apply is verified; acados's are checked and applied either way
        "verified_steps": getattr(controller, "verified_steps", None),
        "closed_loop_s": seconds,
        # acados: every SQP-RTI step's QP (status 0: converged), so that a step whose QP
        # stopped at its cap is counted, and the converged steps' times shown apart
        "qp_steps": None if qp_log is None else len(qp_log),
        "qp_converged": None if qp_log is None else sum(st == 0 for st, _ in qp_log),
        "qp_iterations_median": None if not qp_log else float(np.median(
            [it for _, it in qp_log])),
        "qp_iterations_max": None if not qp_log else int(max(it for _, it in qp_log)),
        "step_ms_median_converged": _converged_median(loop.steps, wall),
        "min_clearance": float(clearance.min()),
        "cost": float(np.sum(cfg.mpc_settings.cost.stage(loop.X[:-1], loop.u,
                                                         cfg.closed_loop_scenario.goal))),
    }


def monte_carlo(cfg, radii, count: int, workers: int, kind: str = "rti") -> dict:
    """Wall time and peak worker memory of a ``count``-trajectory Monte Carlo.

    Run from a fresh child process, so that the peak resident size of its workers
    (``RUSAGE_CHILDREN``) is this run's alone, not that of an earlier run's workers.
    """
    import multiprocessing as mp

    context = mp.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_monte_carlo_child,
                            args=(queue, cfg, radii, count, workers, kind))
    child.start()
    result = queue.get()
    child.join()
    return result


def _trajectories(cfg, radii, count: int, workers: int, kind: str) -> tuple[list, float]:
    """The outcomes of a ``count``-trajectory Monte Carlo of controller ``kind``, and its
    wall time in seconds."""
    cfg = replace(cfg, mpc=_settings(kind, cfg.mpc_settings))
    model = build_model(cfg)
    erosion = as_erosion(radii)
    scenario = cfg.closed_loop_scenario
    judge = TrajectoryJudge(model.system, scenario, cfg.mpc_settings.cost, erosion, model.L)
    begin = time.perf_counter()
    outcomes = run_trajectories(model.system, model.noise if cfg.noisy else None,
                                build_controller_factory(cfg, model, erosion),
                                scenario.start, cfg.T, judge, seed=cfg.seed, count=count,
                                workers=workers, progress=False)
    return outcomes, time.perf_counter() - begin


def _monte_carlo_child(queue, cfg, radii, count: int, workers: int, kind: str) -> None:
    outcomes, seconds = _trajectories(cfg, radii, count, workers, kind)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN if workers > 1 else
                              resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB -> MiB on Linux
    queue.put({"n": count, "workers": workers, "backend": kind, "wall_s": seconds,
               "per_trajectory_s": seconds * workers / count,
               "safe": sum(o.safe for o in outcomes), "peak_worker_mib": peak,
               "fallbacks": int(sum(o.fallback_count for o in outcomes)),
               "steps": int(sum(o.step_times.size for o in outcomes))})


def agreement(cfg, radii, count: int, workers: int) -> dict:
    """``rti`` against ``scp`` on the same ``count`` seeds (the same noise for both): safety,
    fallbacks, the paired cost difference, clearance and wall time of each."""
    runs = {kind: _trajectories(cfg, radii, count, workers, kind) for kind in ("rti", "scp")}
    cost = {k: np.array([o.cost for o in outs]) for k, (outs, _) in runs.items()}
    relative = (cost["rti"] - cost["scp"]) / cost["scp"]
    return {"n": count, "workers": workers,
            "mean_cost_difference": float(cost["rti"].mean() / cost["scp"].mean() - 1),
            "median_paired_difference": float(np.median(relative)),
            **{f"{k}_{name}": value for k, (outs, seconds) in runs.items() for name, value in (
                ("safe", sum(o.safe for o in outs)),
                ("fallbacks", int(sum(o.fallback_count for o in outs))),
                ("steps", int(sum(o.step_times.size for o in outs))),
                ("min_clearance", float(min(o.min_clearance for o in outs))),
                ("wall_s", seconds))}}


def machine() -> dict:
    """Where the numbers come from."""
    return {"cpu": processor(), "cores": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "commit": git_commit(),
            "packages": package_versions(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S %Z")}


def _has_casadi() -> bool:
    # find_spec, not import: the NMPC module is the only one that imports casadi
    return importlib.util.find_spec("casadi") is not None


def run(quad_steps: int, mc_n: int, mc_reference_n: int, workers: int) -> dict:
    """The side-by-side measurements (see the module doc)."""
    results: dict = {"machine": machine(), "steps": {}, "monte_carlo": []}
    for name, (overrides, capped) in SYSTEMS.items():
        cfg, model, radii = load(*overrides)
        kinds = kinds_for(cfg)
        steps = min(cfg.T, quad_steps) if capped else cfg.T
        results["steps"][name] = {k: time_controller(k, cfg, model, radii, steps)
                                  for k in kinds}
        print(name, {k: round(v["step_ms_median"], 2)
                     for k, v in results["steps"][name].items()}, flush=True)
    for name, (hand, declared) in DECLARED.items():
        cfg, model, radii = load(*declared)
        steps = min(cfg.T, quad_steps) if SYSTEMS[hand][1] else cfg.T
        results["steps"][name] = {k: time_controller(k, cfg, model, radii, steps)
                                  for k in kinds_for(cfg) if k in DECLARED_KINDS}
        print(name, {k: round(v["step_ms_median"], 2)
                     for k, v in results["steps"][name].items()}, flush=True)
    cfg, model, radii = load(*SYSTEMS["unicycle"][0])
    results["monte_carlo"].append(monte_carlo(cfg, radii, mc_n, workers, "rti"))
    results["monte_carlo"].append(monte_carlo(cfg, radii, mc_n, workers, "scp"))
    results["monte_carlo"].append(monte_carlo(cfg, radii, mc_reference_n, workers, "cvxpy"))
    qcfg, _, qradii = load(*SYSTEMS["quadrotor"][0])
    for kind in ("rti-daqp", "rti"):  # one 2000-step trajectory per worker
        results["monte_carlo"].append({**monte_carlo(qcfg, qradii, workers, workers, kind),
                                       "system": "quadrotor"})
    return results


def run_scaling(workers: int, sizes: list[int]) -> dict:
    """Fast-path step time vs horizon and obstacles; Monte Carlo wall time vs N."""
    results: dict = {"machine": machine(), "horizon": {}, "obstacles": {}, "monte_carlo": []}
    for m in (10, 20, 40):  # T = 60 so that every horizon fits
        results["horizon"][m] = time_controller(
            "rti", *load(*SYSTEMS["unicycle"][0], "T=60", f"mpc.horizon={m}"), steps=30)
    for per_side in (1, 4, 16):  # smaller circles so that 32 of them still leave the gap
        results["obstacles"][2 * per_side] = time_controller("rti", *load(
            *SYSTEMS["unicycle"][0], f"scenario.layout.per_side={per_side}",
            "scenario.layout.radius=0.12"), steps=30)
    cfg, _, radii = load(*SYSTEMS["unicycle"][0])
    results["monte_carlo"] = [monte_carlo(cfg, radii, n, workers) for n in sizes]
    return results


def _converged_median(steps, wall: np.ndarray) -> float | None:
    """Median step time (ms) over the steps whose solver converged (None: all did or the
    controller is not acados's)."""
    if not steps or all(s.status == StepStatus.SOLVED for s in steps):
        return None
    solved = np.array([s.status == StepStatus.SOLVED for s in steps])
    return 1e3 * float(np.median(wall[solved])) if solved.any() else float("nan")


def markdown(results: dict) -> str:
    """The tables of bench.md."""
    m = results["machine"]
    lines = [f"# Benchmark ({m['date']})", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}; commit "
             f"`{m['commit'][:12]}`. Medians over the steps of one noise-free closed loop per "
             "controller, run one after the other in one process, each after a warm-up loop "
             "of the same steps (every problem built, as acados's solver is before its "
             "loop). cvxpy: the CVXPY reference "
             "(SCP); scp, rti: the direct Clarabel path with each scheme; scp-daqp, rti-daqp: "
             "the condensed dense QP (DAQP; quadratic costs only); casadi: IPOPT NMPC; "
             "acados: SQP-RTI on HPIPM, its plans applied unverified (verified: how many "
             "pass our verification; pipeline/mpc/acados.py says what else differs); "
             "acados-lean: the same task posed as acados's examples pose an NMPC (one "
             "prediction, a quadratic cost, soft obstacle rows, no terminal set; "
             "pipeline/bench/acados_lean.py), its plans applied unverified; "
             "rti-acados: mpc.backend=acados, its plans applied only when verified. "
             "acados's iterations are its QP's (HPIPM), and a step whose QP stopped "
             "unconverged is not a solved step.",
             "",
             "| system | controller | steps | step ms (median) | step ms (p90) | solver ms | "
             "solver share | solves/IPOPT iters | solved steps | verified | closed loop s | "
             "min clearance | cost |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for system, per_kind in results["steps"].items():
        for kind, r in per_kind.items():
            lines.append(
                f"| {system} | {kind} | {r['steps']} | {r['step_ms_median']:.2f} | "
                f"{r['step_ms_p90']:.2f} | {r['solver_ms_median']:.2f} | "
                f"{r['solver_share']:.0%} | {r['iterations_median']:.0f} | "
                f"{r['solved_steps']}/{r['steps']} | {_verified(kind, r)} | "
                f"{r['closed_loop_s']:.2f} | {r['min_clearance']:.3f} | "
                f"{r.get('cost', float('nan')):.1f} |")
        for faster, slower in (("scp", "cvxpy"), ("rti", "scp"), ("rti-daqp", "rti"),
                               ("rti-daqp", "scp"), ("rti", "acados"),
                               ("acados-lean", "rti"), ("acados-lean", "rti-daqp")):
            if faster not in per_kind or slower not in per_kind:
                continue
            ratio = per_kind[slower]["step_ms_median"] / per_kind[faster]["step_ms_median"]
            lines.append(f"| {system} | speed-up {faster} vs {slower} | | {ratio:.1f}x "
                         "| | | | | | | | | |")
        if system in DECLARED:  # declared (CasADi) against hand-written (numba), same run
            hand = results["steps"].get(DECLARED[system][0], {})
            for kind, r in per_kind.items():
                if kind in hand:
                    ratio = r["step_ms_median"] / hand[kind]["step_ms_median"]
                    lines.append(f"| {system} | {kind}: declared / hand-written | | "
                                 f"{ratio:.2f}x | | | | | | | | | |")
    qp_rows = [(system, kind, r) for system, per_kind in results["steps"].items()
               for kind, r in per_kind.items() if r.get("qp_steps")]
    if qp_rows:
        lines += ["", "acados's QPs (every SQP-RTI step, timed loop; HPIPM status 0: "
                  "converged):", "",
                  "| system | controller | QPs converged | QP iterations (median / max) | "
                  "step ms, converged steps only (median) |", "|---" * 5 + "|"]
        for system, kind, r in qp_rows:
            converged = r.get("step_ms_median_converged")
            lines.append(f"| {system} | {kind} | {r['qp_converged']}/{r['qp_steps']} | "
                         f"{r['qp_iterations_median']:.0f} / {r['qp_iterations_max']} | "
                         + ("all steps converged" if converged is None
                            else f"{converged:.2f}") + " |")
    lines += ["", "Monte Carlo (noisy closed loops, parallel worker processes):", "",
              "| system | controller | N | workers | wall s | s per trajectory (per worker) | "
              "safe | fallbacks/steps | peak MiB per worker |", "|---" * 9 + "|"]
    lines += _monte_carlo_lines(results["monte_carlo"])
    return "\n".join(lines) + "\n"


def _verified(kind: str, r: dict) -> str:
    """Plans that passed our verification: all applied ones, except for the baselines."""
    if r.get("verified_steps") is not None:
        return f"{r['verified_steps']}/{r['steps']}"
    return "n/a" if kind == "casadi" else "all applied"


def _monte_carlo_lines(runs: list[dict]) -> list[str]:
    return [f"| {r.get('system', 'unicycle')} | {r['backend']} | {r['n']} | {r['workers']} | "
            f"{r['wall_s']:.1f} | {r['per_trajectory_s']:.3f} | {r['safe']}/{r['n']} | "
            f"{r.get('fallbacks', '-')}/{r.get('steps', '-')} | {r['peak_worker_mib']:.0f} |"
            for r in runs]


def scaling_markdown(results: dict) -> str:
    """The tables of scaling.md."""
    m = results["machine"]
    lines = [f"# Scaling of the fast path ({m['date']})", "",
             f"Machine: {m['cpu']}, {m['cores']} cores; commit `{m['commit'][:12]}`. Unicycle "
             "gap scenario, real-time iteration, noise-free closed loop of 30 steps, medians "
             "over steps.", "",
             "| varied | value | step ms (median) | solves per step (median) | "
             "solver ms per solve | solved steps |", "|---|---|---|---|---|---|"]
    for varied in ("horizon", "obstacles"):
        for value, r in results[varied].items():
            lines.append(f"| {varied} | {value} | {r['step_ms_median']:.1f} | "
                         f"{r['iterations_median']:.0f} | {r['solve_ms_per_iteration']:.2f} | "
                         f"{r['solved_steps']}/{r['steps']} |")
    lines += ["", "| system | controller | N | workers | wall s | s per trajectory (per worker) | "
              "safe | fallbacks/steps | peak MiB per worker |", "|---" * 9 + "|"]
    lines += _monte_carlo_lines(results["monte_carlo"])
    return "\n".join(lines) + "\n"


def agreement_markdown(results: dict) -> str:
    """The table of agreement.md."""
    m, r = results["machine"], results
    lines = [f"# rti against scp on {r['n']} paired seeds ({m['date']})", "",
             f"Machine: {m['cpu']}, {m['cores']} cores; commit `{m['commit'][:12]}`. Unicycle "
             f"gap scenario, noisy closed loops, {r['workers']} workers; trajectory i has the "
             "same noise under both schemes.", "",
             "| scheme | safe | fallbacks/steps | min clearance | wall s |", "|---" * 5 + "|"]
    for kind in ("rti", "scp"):
        lines.append(f"| {kind} | {r[f'{kind}_safe']}/{r['n']} | {r[f'{kind}_fallbacks']}/"
                     f"{r[f'{kind}_steps']} | {r[f'{kind}_min_clearance']:.3f} | "
                     f"{r[f'{kind}_wall_s']:.1f} |")
    lines += ["", f"Mean cost of rti relative to scp: {r['mean_cost_difference']:+.2%}; median "
              f"paired difference {r['median_paired_difference']:+.2%}."]
    return "\n".join(lines) + "\n"


def _write(out: Path, name: str, results: dict, text: str) -> None:
    write_text(out / f"{name}.json", json.dumps(results, indent=2, default=str))
    write_text(out / f"{name}.md", text)
    print(text)


def main(argv: list[str] | None = None) -> None:
    """``python -m pipeline.bench [--out DIR] [--scaling] ...``: measure and write the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    parser.add_argument("--quad-steps", type=int, default=200,
                        help="closed-loop steps of the quadrotor (of its T = 2000)")
    parser.add_argument("--mc-n", type=int, default=100, help="unicycle Monte Carlo size")
    parser.add_argument("--mc-reference-n", type=int, default=10,
                        help="unicycle Monte Carlo size with the CVXPY reference")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scaling", action="store_true",
                        help="instead: step time vs horizon and obstacles, MC wall vs N "
                             "(scaling.json, scaling.md)")
    parser.add_argument("--scaling-n", type=int, nargs="+", default=[100, 1000])
    parser.add_argument("--agreement", type=int, metavar="N",
                        help="instead: rti against scp on N paired unicycle seeds "
                             "(agreement.json, agreement.md)")
    args = parser.parse_args(argv)
    if args.agreement:
        cfg, _, radii = load(*SYSTEMS["unicycle"][0])
        results = {"machine": machine(), **agreement(cfg, radii, args.agreement, args.workers)}
        _write(args.out, "agreement", results, agreement_markdown(results))
        return
    if args.scaling:
        results = run_scaling(args.workers, args.scaling_n)
        _write(args.out, "scaling", results, scaling_markdown(results))
        return
    results = run(args.quad_steps, args.mc_n, args.mc_reference_n, args.workers)
    _write(args.out, "bench", results, markdown(results))


if __name__ == "__main__":
    main()
