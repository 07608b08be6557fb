"""Rerun recordings of closed-loop runs and of sweeps. The only module that imports rerun.

One ``RecordingStream`` per run, saved to a ``.rrd`` file, on a ``step`` timeline:

- ``world/obstacles/j`` the true obstacles (static) and ``world/inflated/j`` their inflation
  by the tube radius at each step;
- ``world/goal`` the goal; ``world/terminal`` the terminal set (the handover set: its hover
  point); ``world/stabiliser_nominal`` the nominal under the
  stabiliser alone; ``world/nominal`` and ``world/actual`` the trajectories
  so far; ``world/plan/nominal`` (x̃) and ``world/plan/measured`` (z) the step's predictions;
  ``world/tube`` the tube circle around the nominal state;
- ``metrics/...`` scalar series: cost, r_t, clearances, solve time.

The 2D view draws in image coordinates (y down); ``world`` carries a y-flip so the plane
looks like the paper's figures (y up). The logged coordinates are the true ones.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from pipeline.erosion import Erosion
from pipeline.scenarios import Scenario
from pipeline.sinks.parquet import thm1_feasible

__all__ = ["ENTITY_PATHS", "log_closed_loop", "log_min_width", "recorded_entity_paths"]

OBSTACLE = [200, 40, 40]
INFLATED = [255, 160, 190]
NOMINAL = [40, 90, 220]
ACTUAL = [220, 110, 20]
PLAN_NOMINAL = [60, 170, 90]
PLAN_MEASURED = [150, 60, 190]
TERMINAL = [30, 150, 30]
STABILISER = [140, 80, 200]
SAMPLE = [230, 150, 90]

# Negative radii are UI points in Rerun: lines keep their width whatever the scene's scale
# (the unicycle spans metres, the quadrotor's tube centimetres).
UI_THICK, UI_LINE, UI_THIN, UI_POINT = -2.5, -1.5, -1.0, -4.0

#: Entity paths every closed-loop recording contains (for tests and tools).
ENTITY_PATHS = (
    "world/goal", "world/terminal", "world/stabiliser_nominal", "world/nominal", "world/actual",
    "world/plan/nominal", "world/plan/measured", "world/tube",
    "metrics/stage_cost", "metrics/r_t", "metrics/clearance_actual",
    "metrics/clearance_nominal_inflated", "metrics/solve_time_ms",
)

_SERIES = {
    "stage_cost": ("stage cost L(X_t, u_t)", [220, 110, 20]),
    "r_t": ("tube radius r_t", [255, 120, 160]),
    "clearance_actual": ("clearance of X_t to obstacles", [200, 40, 40]),
    "clearance_nominal_inflated": ("clearance of x_t to inflated obstacles", [40, 90, 220]),
    "solve_time_ms": ("solver time per step [ms]", [90, 90, 90]),
}


def _blueprint(extent: np.ndarray | None = None) -> rrb.Blueprint:
    # framed on the task (the trajectories, the obstacles, the goal): a hover point that the
    # MPC moves far off would otherwise widen the automatic bounds until the task is a speck
    bounds = None
    if extent is not None:
        low, high = extent.min(axis=0), extent.max(axis=0)
        pad = 0.1 * np.maximum(high - low, 1e-3)
        low, high = low - pad, high + pad
        # the view is in image coordinates: `world`'s y-flip maps y to -y
        bounds = rrb.VisualBounds2D(x_range=[float(low[0]), float(high[0])],
                                    y_range=[float(-high[1]), float(-low[1])])
    return rrb.Blueprint(
        rrb.Horizontal(
            # the view's origin is the root so that the y-flip logged on `world` applies
            rrb.Spatial2DView(origin="/", contents="world/**", name="plane (y up)",
                              visual_bounds=bounds),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="metrics", name="cost and radius",
                                   contents=["metrics/stage_cost", "metrics/r_t"]),
                rrb.TimeSeriesView(origin="metrics", name="clearances",
                                   contents=["metrics/clearance_actual",
                                             "metrics/clearance_nominal_inflated"]),
                rrb.TimeSeriesView(origin="metrics", name="solve time",
                                   contents=["metrics/solve_time_ms"]),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


def log_closed_loop(path: str | Path, *, scenario: Scenario, radii: np.ndarray,
                    X: np.ndarray, x: np.ndarray, steps: list, stage_cost: np.ndarray,
                    clearance_actual: np.ndarray, clearance_nominal: np.ndarray,
                    stabiliser_nominal: np.ndarray | None = None,
                    samples: list | None = None,
                    position: tuple[int, int] = (0, 1), recording_id: str | None = None,
                    name: str = "erosion-mpc run", weight: np.ndarray | None = None,
                    margin: float = 0.0,
                    body_position: Callable[[np.ndarray], np.ndarray] | None = None,
                    body_radii: np.ndarray | None = None) -> Path:
    """Write the recording of one closed-loop run to ``path``.

    Parameters
    ----------
    path : path-like
        The ``.rrd`` file to write.
    scenario : Scenario
    radii : (T + 1,) array
    X, x : (T + 1, n) arrays
        Actual and nominal trajectories.
    steps : list of StepResult
        One per t < T (their plans are drawn).
    stage_cost, clearance_actual, clearance_nominal : (T + 1,) arrays
        Scalar series per step (NaN entries are skipped).
    stabiliser_nominal : (T + 1, n) array, optional
        The nominal under the stabiliser alone, drawn for comparison (Fig. 1(c)).
    samples : list of (T + 1, n) arrays, optional
        Further actual trajectories of a Monte Carlo, drawn whole (static, thin).
    weight : (n, n) array, optional
        The tube's metric (``bound=liu_metric``): the tube and the inflated obstacles are
        drawn with its ellipsoid's shadow instead of discs.
    margin : float
        Added to the obstacles' inflation (a body at a fixed distance from the tracked point,
        :class:`~pipeline.systems.ErrorModel`).
    body_position : callable, optional
        Maps states (K, n) to where the body is (K, 2) (the actual trajectories are drawn
        there); default: the position coordinates.
    body_radii : (T + 1,) array, optional
        A declared body's radii ``κ r_t`` (:mod:`pipeline.mpc.body`): then everything is
        drawn in the body's plane, nominal and plans included, with discs of these radii.
    """
    if body_radii is not None and body_position is not None:
        radii, weight, margin = np.asarray(body_radii, dtype=float), None, 0.0
        plane = body_position
    else:
        def plane(states: np.ndarray) -> np.ndarray:
            return np.asarray(states)[..., list(position)]
    erosion = Erosion(np.asarray(radii, dtype=float), weight, position, margin=margin)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if body_position is None:
        body_position = plane
    X_body = body_position(X)
    x_plane = plane(np.asarray(x))
    goal_plane = plane(np.asarray(scenario.goal, dtype=float))
    extent = np.vstack([X_body, x_plane, goal_plane[None],
                        *[o.boundary() for o in scenario.obstacles]])
    extent = extent[np.all(np.isfinite(extent), axis=1)]
    rec = rr.RecordingStream("erosion-mpc", recording_id=recording_id)
    # sink first, so nothing is lost
    rec.save(path, default_blueprint=_blueprint(extent if extent.size else None))
    rec.send_recording_name(name)
    rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    for k, obstacle in enumerate(scenario.obstacles):
        rec.log(f"world/obstacles/{k}", rr.LineStrips2D([obstacle.boundary()],
                                                         colors=OBSTACLE, radii=UI_THICK),
                static=True)
    shadow = erosion.unit_shadow_outline()
    terminal = scenario.terminal
    rec.log("world/goal", rr.Points2D([goal_plane], colors=TERMINAL, radii=UI_POINT,
                                      labels=["goal"]), static=True)
    # fixed; a hover set follows the plan's hover point below
    if terminal.kind in ("ball", "ellipsoid"):
        rec.log("world/terminal", rr.LineStrips2D([terminal.outline(None)], colors=TERMINAL,
                                                   radii=UI_THICK), static=True)
    if stabiliser_nominal is not None:
        rec.log("world/stabiliser_nominal",
                rr.LineStrips2D([plane(stabiliser_nominal)], colors=STABILISER, radii=UI_LINE,
                                labels=["stabiliser alone (u = 0)"]), static=True)
    for k, sample in enumerate(samples or [], start=1):
        rec.log(f"world/samples/{k}", rr.LineStrips2D([body_position(sample)], colors=SAMPLE,
                                                       radii=UI_THIN), static=True)
    for name_, (label, colour) in _SERIES.items():
        rec.log(f"metrics/{name_}", rr.SeriesLines(names=label, colors=colour), static=True)
    T = X.shape[0] - 1
    for t in range(T + 1):
        rec.set_time("step", sequence=t)
        for k, obstacle in enumerate(scenario.obstacles):
            rec.log(f"world/inflated/{k}", rr.LineStrips2D(
                [erosion.inflated_boundary(obstacle, radii[t])], colors=INFLATED, radii=UI_LINE))
        history = _history(t)  # at most ~MAX_VERTICES per line: the file grows like T, not T²
        rec.log("world/nominal", rr.LineStrips2D([x_plane[history]], colors=NOMINAL,
                                                  radii=UI_LINE))
        rec.log("world/actual", rr.LineStrips2D([X_body[history]], colors=ACTUAL,
                                                 radii=UI_LINE))
        rec.log("world/state", rr.Points2D([x_plane[t], X_body[t]],
                                           colors=[NOMINAL, ACTUAL], radii=UI_POINT,
                                           labels=["x_t (nominal)", "X_t (actual)"]))
        rec.log("world/tube", rr.LineStrips2D([x_plane[t] + radii[t] * shadow],
                                               colors=INFLATED, radii=UI_THIN))
        if t < T:
            step = steps[t]
            rec.log("world/plan/nominal", rr.LineStrips2D([plane(step.plan_x)],
                                                           colors=PLAN_NOMINAL, radii=UI_LINE))
            rec.log("world/plan/measured", rr.LineStrips2D([plane(step.plan_z)],
                                                            colors=PLAN_MEASURED, radii=UI_LINE))
            rec.log("metrics/solve_time_ms", rr.Scalars(step.solve_time * 1e3))
            if terminal.kind == "handover" and step.witness is not None:
                # the handover set's picture is where its stabiliser takes the plan: ĥ
                # (in a declared body's plane, the body at the state ĥ stands for)
                hover = np.asarray(step.witness, dtype=np.float64)
                embed = getattr(terminal, "embed", None)
                if body_radii is not None and embed is not None:
                    hover = plane(np.asarray(embed, dtype=np.float64) @ hover)
                rec.log("world/terminal", rr.Points2D([hover],
                                                      colors=TERMINAL, radii=UI_POINT,
                                                      labels=["hover point h"]))
            elif terminal.kind not in ("ball", "ellipsoid"):
                rec.log("world/terminal", rr.LineStrips2D([terminal.outline(step.witness)],
                                                           colors=TERMINAL, radii=UI_THIN))
        rec.log("metrics/r_t", rr.Scalars(radii[t]))
        for name_, series in (("stage_cost", stage_cost), ("clearance_actual", clearance_actual),
                              ("clearance_nominal_inflated", clearance_nominal)):
            if np.isfinite(series[t]):
                rec.log(f"metrics/{name_}", rr.Scalars(series[t]))
    rec.flush()
    rec.disconnect()
    return path


MAX_VERTICES = 400


def _history(t: int) -> np.ndarray:
    """Indices 0..t, thinned to about MAX_VERTICES, always ending at t."""
    stride = max(1, (t + 1) // MAX_VERTICES)
    return np.unique(np.append(np.arange(0, t + 1, stride), t))


def recorded_entity_paths(path: str | Path) -> set[str]:
    """Entity paths in a recording file (reads it back with the pinned SDK's reader)."""
    from rerun.chunk import RrdReader

    return {str(chunk.entity_path).lstrip("/") for chunk in RrdReader(path).stream()}


def log_sweep(rows, path: str | Path, name: str, widths=None) -> Path:
    """Feasibility, required d_min and mean cost against δ for each bound, on a δ timeline.

    Parameters
    ----------
    rows : pandas.DataFrame
        The gathered runs (columns ``bound``, ``delta``, ``feasible_every_step``,
        ``total_cost``).
    path : path-like
        The ``.rrd`` file to write.
    name : str
        The recording's name.
    widths : pandas.DataFrame, optional
        :func:`pipeline.tasks.gather.required_width` of the rows (a gap-width sweep).
    """
    rec = rr.RecordingStream("erosion-mpc-sweep")
    rec.save(path)
    rec.send_recording_name(name)
    for bound, group in rows.groupby("bound"):
        for delta, at_delta in group.groupby("delta"):
            # sequence = 100·log10(1/δ): the timeline runs from large to small δ
            rec.set_time("minus_log10_delta_x100", sequence=round(-100.0 * float(np.log10(delta))))
            rec.log(f"sweep/feasible_fraction/{bound}",
                    rr.Scalars(float(thm1_feasible(at_delta).mean())))
            cost = at_delta["total_cost"].astype(float)
            if cost.notna().any():
                rec.log(f"sweep/mean_cost/{bound}", rr.Scalars(float(cost.mean())))
            if widths is not None:
                width = widths[(widths.bound == bound) & (widths.delta == delta)]
                if len(width) and np.isfinite(width["min_feasible_d_min"].iloc[0]):
                    rec.log(f"sweep/min_feasible_d_min/{bound}",
                            rr.Scalars(float(width["min_feasible_d_min"].iloc[0])))
    rec.flush()
    rec.disconnect()
    return Path(path)


#: One colour per bound in the narrowest-gap recording (others cycle through the rest).
BOUND_COLOURS = {"liu": [40, 90, 220], "kohler": [220, 60, 40], "kohler_union": [150, 60, 190]}
_SPARE_COLOURS = [[30, 150, 30], [230, 150, 20], [90, 90, 90]]


def log_min_width(results, probes, path: str | Path, name: str,
                  reference: float | None = None) -> Path:
    """The narrowest-gap experiment on a readable δ axis: timeline ``log10(1/δ)``.

    One panel per metric, every bound overlaid and named: the measured narrowest feasible
    width, the analytic widths (2 max_t reach_t; 2 reach at the crossing step), and the
    bisection's probes (feasible and infeasible widths as points, one series each).

    Parameters
    ----------
    results, probes : pandas.DataFrame
        :func:`pipeline.tasks.min_width.run_min_width`'s tables.
    path : path-like
        The ``.rrd`` file to write.
    name : str
        The recording's name.
    reference : float, optional
        A gap width drawn as a constant line (the paper's d_min = 1.04).
    """
    bounds = list(dict.fromkeys(results["bound"]))
    colours = {b: BOUND_COLOURS.get(b, _SPARE_COLOURS[i % len(_SPARE_COLOURS)])
               for i, b in enumerate(bounds)}
    panels = [("narrowest feasible gap width (measured)", "narrowest"),
              ("2 max_t reach_t (analytic; clipped to the bracket)", "max_width"),
              ("2 reach at the crossing step (analytic)", "crossing_width"),
              ("probes of the bisection (filled: feasible)", "probes")]
    # one y range for every panel (the bisection's bracket): the analytic widths of the
    # per-time bounds reach thousands at small δ and would flatten everything else
    top = float(max(probes["d_min"].max(), reference or 0.0)) * 1.05
    views = [rrb.TimeSeriesView(origin=f"/{key}", name=title,
                                axis_y=rrb.ScalarAxis(range=(0.0, top)))
             for title, key in panels]
    rec = rr.RecordingStream("erosion-mpc-min-width")
    rec.save(path, default_blueprint=rrb.Blueprint(rrb.Grid(*views), collapse_panels=True))
    rec.send_recording_name(name)
    for bound in bounds:
        for key in ("narrowest", "max_width", "crossing_width"):
            # points as well as lines: a bound that fits at one δ only still shows
            rec.log(f"{key}/{bound}", rr.SeriesLines(names=bound, colors=colours[bound]),
                    rr.SeriesPoints(names=bound, colors=colours[bound], marker_sizes=3.0),
                    static=True)
        rec.log(f"probes/{bound}/feasible", rr.SeriesPoints(
            names=f"{bound}: feasible", colors=colours[bound], markers="circle",
            marker_sizes=4.0), static=True)
        rec.log(f"probes/{bound}/infeasible", rr.SeriesPoints(
            names=f"{bound}: infeasible", colors=colours[bound], markers="cross",
            marker_sizes=4.0), static=True)
    if reference is not None:
        rec.log("narrowest/reference", rr.SeriesLines(names=f"d_min = {reference:g}",
                                                      colors=[0, 0, 0]), static=True)

    def at(delta: float) -> None:
        # δ = 1e-k sits at k: the axis reads as "log10(1/δ)"
        rec.set_time("log10(1/δ)", sequence=round(-float(np.log10(delta))))

    for row in results.itertuples():
        at(row.delta)
        for key in ("narrowest", "max_width", "crossing_width"):
            value = getattr(row, key)
            if np.isfinite(value):
                rec.log(f"{key}/{row.bound}", rr.Scalars(float(value)))
        if reference is not None:
            rec.log("narrowest/reference", rr.Scalars(float(reference)))
    for row in probes.itertuples():
        at(row.delta)
        kind = "feasible" if row.feasible else "infeasible"
        rec.log(f"probes/{row.bound}/{kind}", rr.Scalars(float(row.d_min)))
    rec.flush()
    rec.disconnect()
    return Path(path)
