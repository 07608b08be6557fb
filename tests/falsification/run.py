"""The falsification run: many random cases against the certificate, counted into one JSON.

    python -m tests.falsification.run --systems 10000 --seed 0 --out results/falsification.json

Case ``i`` is :func:`~tests.falsification.strategies.random_case` ``(seed, i)``, independent
of every other, so the run is resumable: the JSON is rewritten atomically (a temporary file,
then ``os.replace``) after every chunk of cases, and a rerun with the same seed, settings and
certificate code skips the cases it holds. When the code changed in between (a fingerprint
of ``pipeline/certify``, ``pipeline/systems`` and this suite), the old file is moved aside
to ``<out>.stale-<fingerprint>.json`` and the run starts again: results of two versions of
the certificate are never mixed.

The JSON holds ``meta`` (settings, code fingerprint, sessions), ``summary`` (the counts, the
refusals grouped by their first words, the loosest certificate, timings), ``violations`` (each
with its full reproducer: the declaration, the box, S, rows and the oracle's point),
``findings`` (a few examples per kind) and ``records`` (one line per case).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import statistics
import subprocess
import sys
import time
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from tests.falsification.check import (
    CheckSettings,
    Outcome,
    check_case,
    json_safe,
    refusal_reason,
)
from tests.falsification.oracle import OracleSettings
from tests.falsification.strategies import Case, random_case

__all__ = ["code_fingerprint", "main", "summarise"]

REPO = Path(__file__).resolve().parents[2]
#: the code under test and the oracle's: a change in either makes earlier results stale
WATCHED = ("pipeline/certify", "pipeline/systems", "tests/falsification")
#: examples kept per finding kind
EXAMPLES = 5


def code_fingerprint() -> str:
    """A hash of the source files of the certificate, the declared systems and this suite.

    Returns
    -------
    str
        12 hex digits.
    """
    digest = hashlib.sha256()
    for folder in WATCHED:
        for path in sorted((REPO / folder).rglob("*.py")):
            digest.update(str(path.relative_to(REPO)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def _git_head() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, text=True,
                              capture_output=True, check=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None


class _Timeout(BaseException):
    """The case's wall-clock limit (a BaseException: no ``except Exception`` swallows it)."""


def _alarm(signum: int, frame: FrameType | None) -> None:
    raise _Timeout


def _record(index: int, case: Case, outcome: Outcome) -> dict[str, Any]:
    names = (*case.declaration["states"], *case.declaration["inputs"])
    record: dict[str, Any] = {"index": index, "status": outcome.status,
                              "seconds": round(outcome.seconds, 4),
                              "certificate_seconds": round(outcome.certificate_seconds, 4)}
    if outcome.status == "certified":
        record.update(L=outcome.L, oracle=outcome.oracle, ratio=outcome.ratio)
    if outcome.status in ("refused", "rejected") and outcome.message:
        record["reason"] = refusal_reason(outcome.message, names)
    if outcome.violations:
        record["violations"] = sorted({v["kind"] for v in outcome.violations})
    if outcome.findings:
        record["findings"] = sorted({f["kind"] for f in outcome.findings})
    if outcome.ulp_misses:
        record["ulp_misses"] = outcome.ulp_misses
    return json_safe(record)


def summarise(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The counts of a run's records.

    Parameters
    ----------
    records : list of dict
        One per case (``_record``).

    Returns
    -------
    dict
    """
    status = Counter(r["status"] for r in records)
    violations = Counter(k for r in records for k in r.get("violations", []))
    findings = Counter(k for r in records for k in r.get("findings", []))
    refusals = Counter(r["reason"] for r in records if r["status"] == "refused")
    rejections = Counter(r["reason"] for r in records if r["status"] == "rejected")
    ratios = [(r["ratio"], r["index"]) for r in records
              if isinstance(r.get("ratio"), float) and r["status"] == "certified"]
    seconds = [r["seconds"] for r in records]
    certificate = [r["certificate_seconds"] for r in records]
    summary: dict[str, Any] = {
        "systems": len(records),
        "rejected_at_declaration": status["rejected"],
        "certified": status["certified"],
        "refused": status["refused"],
        "crashed": status["crashed"],
        "timeouts": status["timeout"],
        "oracle_errors": status["oracle_error"],
        "systems_with_violations": sum(1 for r in records if r.get("violations")),
        "violations": dict(violations),
        "findings": dict(findings),
        "ulp_misses": sum(r.get("ulp_misses", 0) for r in records),
        "refusal_reasons": dict(refusals.most_common()),
        "rejection_reasons": dict(rejections.most_common(10)),
    }
    if ratios:
        loosest = max(ratios)
        summary["loosest_ratio"] = {"ratio": loosest[0], "index": loosest[1]}
        summary["median_ratio"] = statistics.median(r for r, _ in ratios)
        values = np.array([r for r, _ in ratios])
        summary["ratio_quantiles"] = {f"q{q}": float(np.quantile(values, q / 100))
                                      for q in (90, 99, 99.9)}
        # the loosest few: an oracle that cannot resolve f (cos of 1e23) also shows up here
        summary["loosest_cases"] = [index for _, index in sorted(ratios)[::-1][:5]]
    if seconds:
        summary["seconds_per_system"] = {
            "mean": statistics.fmean(seconds), "median": statistics.median(seconds),
            "max": max(seconds), "certificate_mean": statistics.fmean(certificate)}
    return summary


def _write(path: Path, state: dict[str, Any]) -> None:
    """Atomically: a killed run leaves the previous complete file, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(json.dumps(state, indent=1, default=str) + "\n")
    os.replace(temporary, path)


def _settings_key(args: argparse.Namespace, settings: CheckSettings) -> dict[str, Any]:
    return {"seed": args.seed, "check": asdict(settings)}


def _load(path: Path, key: dict[str, Any], fingerprint: str, fresh: bool) -> dict[str, Any] | None:
    """The earlier state of this run to resume, or None (moved aside if stale)."""
    if fresh or not path.exists():
        return None
    try:
        state = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        print(f"{path}: unreadable, starting again", file=sys.stderr)
        return None
    meta = state.get("meta", {})
    if meta.get("key") == key and meta.get("fingerprint") == fingerprint:
        return state
    stale = path.with_name(f"{path.stem}.stale-{meta.get('fingerprint', 'unknown')}.json")
    os.replace(path, stale)
    print(f"{path}: other settings or certificate code; moved to {stale}, starting again",
          file=sys.stderr)
    return None


def _run_one(index: int, seed: int, settings: CheckSettings, timeout: float
             ) -> tuple[Case, Outcome, dict[str, Any] | None]:
    """One case, with a wall-clock limit; an oracle failure is recorded, not raised."""
    case = random_case(seed, index)
    signal.setitimer(signal.ITIMER_REAL, timeout)
    try:
        outcome = check_case(case, settings, index)
        return case, outcome, None
    except _Timeout:
        return case, Outcome("timeout", f"over {timeout} s", seconds=timeout), None
    except Exception as error:  # an oracle defect: record the case and keep going
        return case, Outcome("oracle_error", repr(error)[:500]), {
            "index": index, "error": repr(error)[:2000], "case": case.to_json()}
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)


def _print_table(summary: dict[str, Any], wall: float) -> None:
    rows = [("systems", summary["systems"]),
            ("rejected at declaration", summary["rejected_at_declaration"]),
            ("certified", summary["certified"]), ("refused", summary["refused"]),
            ("crashed", summary["crashed"]), ("timeouts", summary["timeouts"]),
            ("oracle errors", summary["oracle_errors"]),
            ("systems with violations", summary["systems_with_violations"])]
    rows += [(f"  violation: {k}", v) for k, v in sorted(summary["violations"].items())]
    rows += [(f"  finding: {k}", v) for k, v in sorted(summary["findings"].items())]
    rows.append(("enclosure misses < tolerance", summary["ulp_misses"]))
    if "loosest_ratio" in summary:
        rows.append(("loosest L / oracle", f"{summary['loosest_ratio']['ratio']:.6g} "
                                           f"(case {summary['loosest_ratio']['index']})"))
        rows.append(("median L / oracle", f"{summary['median_ratio']:.6g}"))
    if "seconds_per_system" in summary:
        timing = summary["seconds_per_system"]
        rows.append(("s per system (mean/max)", f"{timing['mean']:.3f} / {timing['max']:.2f} "
                                                f"(certificate {timing['certificate_mean']:.3f})"))
    rows.append(("wall time (all sessions)", f"{wall:.1f} s"))
    width = max(len(name) for name, _ in rows)
    for name, value in rows:
        print(f"{name:<{width}}  {value}")
    if summary["refusal_reasons"]:
        print("refusals by reason:")
        for reason, count in list(summary["refusal_reasons"].items())[:12]:
            print(f"  {count:>6}  {reason}")


def main(argv: list[str] | None = None) -> int:
    """Run (or resume) a falsification run.

    Parameters
    ----------
    argv : list of str, optional
        The command line (``sys.argv[1:]`` when omitted).

    Returns
    -------
    int
        1 if any violation was found, else 0.
    """
    parser = argparse.ArgumentParser(prog="python -m tests.falsification.run",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--systems", type=int, default=10_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=REPO / "results" / "falsification.json")
    parser.add_argument("--budget", type=int, default=2000, help="the certificate's sub-boxes")
    parser.add_argument("--tol", type=float, default=1e-3, help="the certificate's tol")
    parser.add_argument("--chunk", type=int, default=50, help="cases between writes")
    parser.add_argument("--timeout", type=float, default=60.0, help="seconds per case")
    parser.add_argument("--fresh", action="store_true", help="ignore an earlier file")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--second-order", action="store_true",
                        help="certify smooth cases with the second-order bound too")
    args = parser.parse_args(argv)

    settings = CheckSettings(tol=args.tol, budget=args.budget, oracle=OracleSettings(),
                             seed=args.seed, second_order=args.second_order)
    key = _settings_key(args, settings)
    fingerprint = code_fingerprint()
    state = _load(args.out, key, fingerprint, args.fresh) or {
        "meta": {"key": key, "fingerprint": fingerprint, "git": _git_head(), "sessions": []},
        "summary": {}, "violations": [], "findings": {}, "oracle_errors": [], "records": []}
    records: list[dict[str, Any]] = state["records"]
    done = {r["index"] for r in records}
    todo = [i for i in range(args.systems) if i not in done]
    session = {"started": time.strftime("%Y-%m-%dT%H:%M:%S"), "git": _git_head(),
               "seconds": 0.0, "cases": 0}
    state["meta"]["sessions"].append(session)
    previous = sum(s.get("seconds", 0.0) for s in state["meta"]["sessions"][:-1])
    signal.signal(signal.SIGALRM, _alarm)
    began = time.perf_counter()
    last_write = began

    def flush() -> None:
        session["seconds"] = round(time.perf_counter() - began, 2)
        state["summary"] = summarise(records)
        state["summary"]["wall_seconds"] = round(previous + session["seconds"], 2)
        _write(args.out, state)

    progress: Any = todo
    if not args.quiet:
        try:
            from tqdm import tqdm
            progress = tqdm(todo, desc="falsification", unit="case", file=sys.stderr)
        except ImportError:
            pass
    since = 0
    try:
        for index in progress:
            case, outcome, oracle_error = _run_one(index, args.seed, settings, args.timeout)
            records.append(_record(index, case, outcome))
            if oracle_error:
                state["oracle_errors"].append(oracle_error)
            for violation in outcome.violations:
                state["violations"].append(json_safe({"index": index, **violation,
                                                       "L": outcome.L, "case": case.to_json()}))
            for finding in outcome.findings:
                examples = state["findings"].setdefault(finding["kind"], [])
                if len(examples) < EXAMPLES:
                    examples.append(json_safe({"index": index, **finding, "L": outcome.L,
                                                "case": case.to_json()}))
            session["cases"] += 1
            since += 1
            if since >= args.chunk or time.perf_counter() - last_write > 60:
                flush()
                since, last_write = 0, time.perf_counter()
    finally:
        records.sort(key=lambda r: r["index"])
        flush()
    _print_table(state["summary"], state["summary"]["wall_seconds"])
    print(f"written: {args.out}")
    return 1 if state["summary"]["systems_with_violations"] else 0


if __name__ == "__main__":
    sys.exit(main())
