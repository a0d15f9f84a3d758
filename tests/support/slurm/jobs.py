"""What a test asks the cluster about its jobs, and the faults it injects: ``sacct``, ``scancel``, a requeue."""
from __future__ import annotations

import subprocess
import time

from support.slurm.cluster import Cluster

#: ``sacct`` columns :func:`accounting` reads.
SACCT_FIELDS = ("JobID", "JobIDRaw", "State", "NodeList", "Elapsed", "ExitCode")


def _run(cluster: Cluster, *args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    done = subprocess.run(list(args), capture_output=True, text=True, timeout=timeout, env=cluster.env())
    if done.returncode != 0:
        raise RuntimeError(f"`{' '.join(args)}` failed (exit {done.returncode}): {done.stderr.strip()}")
    return done


def accounting(cluster: Cluster, array_job: str, duplicates: bool = False) -> list[dict]:
    """The allocations (``sacct -X``) of job ``array_job`` and its array tasks, one dict per record.

    With ``duplicates`` every record Slurm kept, a requeued attempt's included
    (``sacct --duplicates``): a task requeued once then has a ``REQUEUED`` record and the
    record of its last attempt.
    """
    args = ["sacct", "-X", "-n", "-P", "-o", ",".join(SACCT_FIELDS), "-j", str(array_job)]
    if duplicates:
        args.append("--duplicates")
    rows = [line.split("|") for line in _run(cluster, *args).stdout.splitlines() if line.strip()]
    return [dict(zip(SACCT_FIELDS, row)) for row in rows]


def scancel(cluster: Cluster, job_id: str) -> None:
    """Cancel one job (``123_4`` for an array task): SIGTERM, then SIGKILL after ``KillWait``."""
    _run(cluster, "scancel", str(job_id))


def requeue_now(cluster: Cluster, job_id: str, timeout: float = 60.0) -> float:
    """``scontrol requeue`` a running job, as preemption does, and let it start again at once.

    Slurm holds a requeued batch job back (its begin time two minutes ahead, so a node that
    keeps failing it is not hammered); on a one-node test cluster that is only waiting, so its
    start time is set back to now as soon as the job is pending again.  Returns the seconds
    until that update was accepted.

    Raises
    ------
    TimeoutError
        The job was not pending again within ``timeout`` seconds.
    """
    t0 = time.monotonic()
    _run(cluster, "scontrol", "requeue", str(job_id))
    said = ""
    while time.monotonic() - t0 < timeout:
        # pending again once the killed attempt is gone (not while it is still COMPLETING)
        state = subprocess.run(["squeue", "-h", "-j", str(job_id), "-o", "%T"], capture_output=True, text=True,
                               timeout=30, env=cluster.env()).stdout.strip()
        if state == "PENDING":
            done = subprocess.run(["scontrol", "update", f"JobId={job_id}", "StartTime=now"], capture_output=True,
                                  text=True, timeout=30, env=cluster.env())
            if done.returncode == 0:
                return time.monotonic() - t0
            said = done.stderr.strip()
        time.sleep(0.5)
    raise TimeoutError(f"job {job_id} not pending {timeout:.0f} s after `scontrol requeue` "
                       f"(`scontrol update StartTime=now` said {said!r})")
