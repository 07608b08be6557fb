"""Fitted contraction metrics on disk: one ``.npz`` per key, written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.metric import METRIC_FIELDS, Metric, MetricSettings
from pipeline.sinks.atomic import replace_atomically

__all__ = ["NpzMetricCache", "metric_cache"]


def metric_cache(settings: MetricSettings) -> NpzMetricCache | None:
    """The cache ``settings.cache`` names, or None when it is null."""
    return NpzMetricCache(settings.cache) if settings.cache is not None else None


class NpzMetricCache:
    """A :class:`~pipeline.metric.MetricCache` in a directory (``<key>.npz`` per entry)."""

    def __init__(self, directory: str | Path) -> None:
        self.directory = Path(directory)

    def path(self, key: str) -> Path:
        """The file of ``key``."""
        return self.directory / f"{key}.npz"

    def load(self, key: str) -> list[Metric] | None:
        """The metrics stored under ``key``, or None."""
        path = self.path(key)
        if not path.is_file():
            return None
        with np.load(path) as data:
            return [Metric(M=data["M"][i], **{f: data[f][i].item() for f in METRIC_FIELDS})
                    for i in range(data["M"].shape[0])]

    def store(self, key: str, metrics: list[Metric]) -> None:
        """Write ``metrics`` under ``key`` (a reader sees the old file or the new one)."""
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as handle:  # a file handle: np.savez would append ".npz"
                arrays = {f: np.array([getattr(m, f) for m in metrics]) for f in METRIC_FIELDS}
                np.savez(handle, M=np.stack([m.M for m in metrics]), **arrays)  # type: ignore[arg-type]

        replace_atomically(self.path(key), write)
