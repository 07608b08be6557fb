"""ampyc's own probabilistic reachable sets on its segway example, as JSON on stdout.

Runs in an environment with ``ampyc==0.0.3`` installed (``make peers`` makes one; ampyc pulls
in Jupyter and Qt, so it stays out of the project's own environment). For each δ it calls
ampyc's ``compute_prs`` at ``p = 1 - δ`` (per time, as ampyc's SMPC uses it) and at
``p = 1 - δ/T`` (a union bound over the horizon), with ampyc's ``SMPCParams`` system, and
prints the largest state tightening over t of each constraint row and the tube gain K.

    python tests/peers/ampyc_segway.py 0.1 0.01 0.001
"""

from __future__ import annotations

import json
import sys

import numpy as np
from ampyc.params import SMPCParams
from ampyc.systems import LinearSystem
from ampyc.utils.set_computation import compute_prs


def main(deltas: list[float]) -> None:
    """Print ``{"K": ..., "rows": ..., "per_time": {δ: [...]}, "union": {δ: [...]}}``."""
    params = SMPCParams()
    system = LinearSystem(params.sys)
    T = params.sim.num_steps
    result: dict[str, object] = {"T": T, "rows": np.asarray(system.X.A).tolist(),
                                 "per_time": {}, "union": {}}
    for delta in deltas:
        for key, p in (("per_time", 1.0 - delta), ("union", 1.0 - delta / T)):
            x_tight, _, _, _, _, K = compute_prs(system, p, T)
            result[key][str(delta)] = np.max(x_tight, axis=1).tolist()  # type: ignore[index]
            result["K"] = np.asarray(K).ravel().tolist()
    json.dump(result, sys.stdout)


if __name__ == "__main__":
    main([float(v) for v in sys.argv[1:]])
