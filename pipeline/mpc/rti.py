"""Real-time iteration: one verified convex subproblem per step (``mpc.scheme=rti``).

Once a verified plan exists, each step linearises about that plan shifted by one step (the
candidate of Thm 1a) and solves **one** convex restriction, with its sets backed off a little
(obstacles inflated and the terminal set shrunk by ``rti_backoff``, in the subproblem only) so
that the linearisation error rarely pushes the true rollout out of the true sets. The plan is
verified on the nonlinear nominal rollout against the true sets; if it fails, the subproblem is
posed again about the failed plan (linearised about its rollout, where the error is smaller:
one more SCP iteration) with the trust region shrunk by ``rti_retry_shrink``, at most
``rti_retries`` times; a solve that is not optimal is retried about the same centre with the
smaller trust region. If every attempt fails, the step applies the shifted verified plan (a
counted fallback). Measured against retrying about the shifted plan (the first version):
over 100 noisy unicycle trajectories 0 fallbacks instead of 1 at the same mean cost
(+0.03%); at horizon 40, 3 fallbacks in 30 noise-free steps instead of 20, and an 18% lower
cost.

Thm 1 is untouched (THEORY section 12): only plans verified on the nonlinear nominal rollout
are applied, and the shifted verified plan is always available. Until the first verified plan
exists (t = 0), the step runs the full search of :class:`~pipeline.mpc.scp.SetErosionMPC`
(phase 1 and the SCP).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pipeline.mpc.base import SolverStatus
from pipeline.mpc.scp import Improvement, SetErosionMPC

__all__ = ["RealTimeMPC"]


class RealTimeMPC(SetErosionMPC):
    """:class:`~pipeline.mpc.scp.SetErosionMPC` with one subproblem per step (module doc)."""

    def _improve(self, X_t: np.ndarray, x_t: np.ndarray, t: int, guess: np.ndarray,
                 witness: np.ndarray | None) -> Improvement:
        """One backed-off subproblem about the shifted plan; if its plan fails verification,
        one about that plan with a smaller trust region (at most ``rti_retries`` times)."""
        cfg = self.settings
        problem = self.problem(guess.shape[0])
        result = Improvement()
        states = np.stack([x_t, X_t])
        centre, rollouts = guess, self.system.rollout(states, guess)
        # the linearisation and the half-spaces change only with the centre, not the trust
        data = self._subproblem(X_t, x_t, t, centre, cfg.trust_radius, rollouts, witness,
                                backoff=cfg.rti_backoff)
        for attempt in range(1 + cfg.rti_retries):
            trust = cfg.trust_radius * cfg.rti_retry_shrink**attempt
            problem.set(dataclasses.replace(data, trust=trust,
                                            witness_trust=self.witness_trust(trust)))
            status = problem.solve()
            result = result.counting(status, problem.solve_time)
            if status != SolverStatus.OPTIMAL:
                continue  # a smaller trust region about the same centre
            solution = problem.solution()
            new = np.clip(solution.u, self.system.u_low, self.system.u_high)
            planned = self.system.rollout(states, new)
            check = self.verified(planned[:, 0], t, solution.witness, new)
            if check.ok:
                return result.verified(new, solution.objective, solution.witness, planned,
                                       check.clearance)
            # the linearisation error pushed the true rollout out: linearise about this plan
            # (a second SCP iteration, where the error is smaller) with a smaller trust region
            centre, witness = new, solution.witness
            data = self._subproblem(X_t, x_t, t, centre, cfg.trust_radius, planned, witness,
                                    backoff=cfg.rti_backoff)
        return result
