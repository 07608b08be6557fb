"""Markdown tables with one column per δ (the claims, the coverage checks, the narrowest gaps)."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

import numpy as np
import pandas as pd

__all__ = ["at_delta", "delta_table"]


def at_delta(frame: pd.DataFrame, delta: float) -> pd.DataFrame:
    """The rows of ``frame`` at ``delta`` (its ``delta`` column equal up to rounding)."""
    return frame[np.isclose(frame["delta"].astype(float), delta, rtol=1e-9, atol=0.0)]


def delta_table(first: str, deltas: Sequence[float],
                groups: Iterable[tuple[str, pd.DataFrame]],
                cell: Callable[[pd.DataFrame], str]) -> list[str]:
    """Lines of a table: a header ``first | δ = ...``, then one row per (label, group), its
    cell at each δ ``cell(rows of the group at that δ)`` (they may be none)."""
    lines = ["| " + first + " | " + " | ".join(f"δ = {d:g}" for d in deltas) + " |",
             "|---|" + "---|" * len(deltas)]
    for label, group in groups:
        lines.append(f"| {label} | " + " | ".join(cell(at_delta(group, d)) for d in deltas)
                     + " |")
    return lines
