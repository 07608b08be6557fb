"""The Slurm launcher of a sweep: submitit's, made resumable and bounded (``hydra/launcher=slurm``).

Hydra's submitit launcher submits one array task per job and waits for every result. Two
things it does not do, which a long sweep on a cluster needs:

- **Finished jobs are not submitted.** Before submission each job's config is composed and
  keyed as the job itself would key it (:mod:`pipeline.tasks.jobstore`); a job whose output
  directory already holds its complete results is skipped here, not inside an allocation
  that waits in the queue only to exit. A re-submitted sweep queues only what is missing.
- **The wait is bounded.** Array tasks are polled; one that ends without a result (cancelled
  while pending, failed, timed out, lost from accounting) is reported with its state and the
  sweep goes on to its end callbacks (gathering, merging shards), which list what is
  incomplete. ``wait_limit_min`` bounds the whole wait. Kill-and-rerun with the same
  ``hydra.sweep.dir`` resumes: finished jobs are kept, the rest are submitted again.
"""

from __future__ import annotations

import copy
import logging
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, cast

from hydra.core.singleton import Singleton
from hydra.core.utils import JobReturn, JobStatus, filter_overrides
from hydra_plugins.hydra_submitit_launcher.config import BaseQueueConf
from hydra_plugins.hydra_submitit_launcher.submitit_launcher import SlurmLauncher
from omegaconf import OmegaConf, open_dict

from pipeline.tasks import jobstore

__all__ = ["ResumableSlurmLauncher"]

log = logging.getLogger(__name__)

#: Slurm job states after which no result will come (sacct's words; "CANCELLED by <uid>").
ENDED_WITHOUT_RESULT = ("BOOT_FAIL", "CANCELLED", "DEADLINE", "FAILED", "NODE_FAIL",
                        "OUT_OF_MEMORY", "PREEMPTED", "REVOKED", "TIMEOUT")


class ResumableSlurmLauncher(SlurmLauncher):
    """submitit's Slurm launcher that skips finished jobs and bounds its wait (module doc).

    Parameters
    ----------
    wait_limit_min : float
        Give up waiting for the sweep's tasks after this many minutes (they keep running;
        a re-run collects what finished).
    poll_s : float
        Seconds between polls of the tasks' states.
    gone_grace_s : float
        A task that is neither done nor in Slurm's queue for this long is reported lost
        (e.g. cancelled while pending).
    **params
        The submitit launcher's parameters (``conf/hydra/launcher/slurm.yaml``).
    """

    def __init__(self, wait_limit_min: float = 1440.0, poll_s: float = 5.0,
                 gone_grace_s: float = 30.0, **params: Any) -> None:
        super().__init__(**params)
        self.wait_limit_min, self.poll_s, self.gone_grace_s = (
            wait_limit_min, poll_s, gone_grace_s)

    # --- which jobs still need to run -------------------------------------------------------

    def _finished(self, overrides: Sequence[str], idx: int) -> Path | None:
        """The job's output directory if it already holds its complete results."""
        sweep_config = self.hydra_context.config_loader.load_sweep_config(
            self.config, list(overrides))
        with open_dict(sweep_config.hydra.job):
            sweep_config.hydra.job.num = idx
        out_dir = Path(str(sweep_config.hydra.sweep.dir)) / str(sweep_config.hydra.sweep.subdir)
        task = copy.deepcopy(sweep_config)
        with open_dict(task):
            del task["hydra"]
        raw = cast(dict[str, Any], OmegaConf.to_container(task, resolve=True))
        if raw.get("force") or not jobstore.is_complete(out_dir, jobstore.config_hash(raw)):
            return None
        return out_dir

    def _without_value(self, overrides: Sequence[str], out_dir: Path) -> JobReturn:
        """A job's return when it was not run here (complete already, or lost): no value, and
        COMPLETED so that the sweep goes on to its end callbacks, which report the job."""
        ret = JobReturn(overrides=list(overrides), working_dir=str(out_dir),
                        task_name=str(self.config.hydra.job.name), status=JobStatus.COMPLETED)
        ret.return_value = None
        return ret

    # --- submission and the bounded wait ----------------------------------------------------

    def _executor(self):
        import submitit

        init_keys = {"submitit_folder", "max_num_timeout"}
        executor = submitit.AutoExecutor(
            cluster=self._EXECUTOR, folder=self.params["submitit_folder"],
            **({f"{self._EXECUTOR}_max_num_timeout": self.params["max_num_timeout"]}
               if "max_num_timeout" in self.params else {}))
        base = set(OmegaConf.structured(BaseQueueConf).keys())
        executor.update_parameters(**{
            key if key in base else f"{self._EXECUTOR}_{key}": value
            for key, value in self.params.items() if key not in init_keys})
        return executor

    def launch(self, job_overrides: Sequence[Sequence[str]],
               initial_job_idx: int) -> Sequence[JobReturn]:
        """Submit the jobs whose results are not complete yet; wait for them, bounded."""
        sweep_dir = Path(str(self.config.hydra.sweep.dir))
        sweep_dir.mkdir(parents=True, exist_ok=True)
        returns: dict[int, JobReturn] = {}
        job_params = []
        overrides_of = {initial_job_idx + k: list(o) for k, o in enumerate(job_overrides)}
        for idx, overrides in overrides_of.items():
            done = self._finished(overrides, idx)
            if done is not None:
                log.info(f"\t#{idx} : complete in {done}, not submitted")
                returns[idx] = self._without_value(overrides, done)
                continue
            log.info(f"\t#{idx} : {' '.join(filter_overrides(overrides))}")
            job_params.append((overrides, "hydra.sweep.dir", idx, f"job_id_for_{idx}",
                               Singleton.get_state()))
        print(f"slurm: {len(job_params)} jobs submitted, {len(returns)} already complete "
              f"(sweep {sweep_dir})", flush=True)
        if job_params:
            jobs = self._executor().map_array(self, *zip(*job_params, strict=True))
            lost = self._wait({params[2]: job for params, job in
                               zip(job_params, jobs, strict=True)}, returns)
            for idx, why in sorted(lost.items()):
                print(f"slurm: job #{idx} ended without a result ({why}); re-run the sweep "
                      "with the same hydra.sweep.dir to redo it", flush=True)
                returns[idx] = self._without_value(overrides_of[idx], sweep_dir / str(idx))
        return [returns[idx] for idx in overrides_of]

    def _wait(self, jobs: dict, returns: dict[int, JobReturn]) -> dict[int, str]:
        """Collect results until every task ended or the limit passed; returns the lost ones
        (index -> why)."""
        deadline = time.monotonic() + 60.0 * self.wait_limit_min
        gone_since: dict[int, float] = {}
        lost: dict[int, str] = {}
        while jobs:
            queued = _queued()
            for idx, job in list(jobs.items()):
                state = str(job.state)
                if job.done():
                    try:
                        returns[idx] = job.results()[0]
                    except Exception as error:  # no result: the task's failure stays local
                        lost[idx] = f"{state}: {type(error).__name__}: {error}"
                    del jobs[idx]
                elif state.split(" ")[0] in ENDED_WITHOUT_RESULT:
                    lost[idx] = state
                    del jobs[idx]
                elif queued is not None and str(job.job_id) not in queued:
                    # not in the queue and not done: a task cancelled while pending never
                    # gets its own accounting record (sacct keeps a stale pending range)
                    since = gone_since.setdefault(idx, time.monotonic())
                    if time.monotonic() - since > self.gone_grace_s:
                        lost[idx] = f"CANCELLED while pending: gone from the queue ({state})"
                        del jobs[idx]
                else:
                    gone_since.pop(idx, None)
            if jobs and time.monotonic() > deadline:
                for idx, job in jobs.items():
                    lost[idx] = (f"still {job.state} after wait_limit_min = "
                                 f"{self.wait_limit_min:g} (not cancelled)")
                break
            if jobs:
                time.sleep(self.poll_s)
        return lost


def _queued() -> set[str] | None:
    """Job ids in Slurm's queue, array tasks one by one (None if squeue does not answer)."""
    try:
        done = subprocess.run(["squeue", "-h", "-r", "-o", "%i"], capture_output=True,
                              text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return set(done.stdout.split()) if done.returncode == 0 else None
