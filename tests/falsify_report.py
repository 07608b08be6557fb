"""The falsification run's counts as Markdown: a committed table and the block in docs/bounds.md.

    python -m tests.falsify_report results/falsification.json \\
        --markdown results/falsification.md --docs docs/bounds.md

The docs block lies between ``<!-- falsify:begin -->`` and ``<!-- falsify:end -->`` and is
replaced whole; everything else in the file is left as it is.
"""

from __future__ import annotations

import argparse
import json
import os
import re
from pathlib import Path
from typing import Any

__all__ = ["main", "markdown"]

BEGIN, END = "<!-- falsify:begin -->", "<!-- falsify:end -->"


def markdown(state: dict[str, Any]) -> str:
    """The counts of a run (its ``summary`` and ``meta``) as a table and a note."""
    summary, meta = state["summary"], state.get("meta", {})
    loosest = summary.get("loosest_ratio", {})
    quantiles = summary.get("ratio_quantiles", {})
    seconds = summary.get("seconds_per_system", {})
    rows = [
        ("generated systems", summary["systems"]),
        ("rejected at declaration", summary["rejected_at_declaration"]),
        ("certified", summary["certified"]),
        ("refused in one line", summary["refused"]),
        ("crashed or timed out", summary["crashed"] + summary["timeouts"]),
        ("**violations** (systems)", f"**{summary['systems_with_violations']}**"),
        ("certificate / oracle: median, q99, loosest",
         f"{summary.get('median_ratio', float('nan')):.6f}, "
         f"{quantiles.get('q99', float('nan')):.3f}, {loosest.get('ratio', float('nan')):.3g}"),
        ("seconds per system (mean; the certificate's own)",
         f"{seconds.get('mean', float('nan')):.3f}; "
         f"{seconds.get('certificate_mean', float('nan')):.3f}"),
    ]
    lines = ["| | |", "|---|---|", *(f"| {name} | {value} |" for name, value in rows)]
    reasons = summary.get("refusal_reasons", {})
    top = "; ".join(f"{reason.split(' / ')[-1]} ({count})"
                    for reason, count in list(reasons.items())[:8])
    seed = meta.get("key", {}).get("seed", "?")
    note = (f"\n*`make falsify`: seed {seed}, the certificate's code "
            f"{meta.get('fingerprint', '?')}"
            + (f" (run at git {meta['git']})" if meta.get("git") else "")
            + f". A violation is a certificate below the oracle's sampled and optimised "
            f"‖S J S⁻¹‖₂ (J by central differences of `step`), a secant ratio above it, or an "
            f"enclosure of f or J missing a 60-digit value. Most frequent refusals: {top}.*")
    return "\n".join(lines) + "\n" + note + "\n"


def _write(path: Path, text: str) -> None:
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    temporary.write_text(text)
    os.replace(temporary, path)


def main(argv: list[str] | None = None) -> None:
    """Render the run's JSON into ``--markdown`` and the marked block of ``--docs``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--markdown", type=Path, required=True)
    parser.add_argument("--docs", type=Path)
    args = parser.parse_args(argv)
    text = markdown(json.loads(args.run.read_text()))
    _write(args.markdown, text)
    if args.docs is not None:
        docs = args.docs.read_text()
        pattern = re.compile(re.escape(BEGIN) + ".*?" + re.escape(END), re.S)
        if not pattern.search(docs):
            raise SystemExit(f"{args.docs}: no {BEGIN} ... {END} block")
        _write(args.docs, pattern.sub(lambda _: f"{BEGIN}\n{text}{END}", docs))
    print(text, end="")


if __name__ == "__main__":
    main()
