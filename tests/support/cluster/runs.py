"""What a tracking server holds, as plain JSON-able dicts (for checks run beside the server).

A trial cluster in a network namespace is reachable only from inside it, so the checks are
made by ``python -m support.cluster runs|wait-run`` run there; the same calls work
against any server.
"""
from __future__ import annotations

import time

#: Metric whose per-iteration history :func:`experiment_runs` counts.
HISTORY_KEY = "em.log_likelihood"


def _client(tracking_uri: str):
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=tracking_uri)


def run_record(client, run, history_key: str = HISTORY_KEY) -> dict:
    """One run as a dict: ids, name, status, tags, params, final metrics, a metric history,
    the artifact URI and the artifact paths (top level)."""
    history = [m.value for m in sorted(client.get_metric_history(run.info.run_id, history_key),
                                       key=lambda m: m.step)]
    return {
        "run_id": run.info.run_id,
        "run_name": run.info.run_name,
        "status": run.info.status,
        "start_time": run.info.start_time,
        "end_time": run.info.end_time,
        "tags": dict(run.data.tags),
        "params": dict(run.data.params),
        "metrics": dict(run.data.metrics),
        "history": {history_key: history},
        "artifact_uri": run.info.artifact_uri,
        "artifacts": sorted(f.path for f in client.list_artifacts(run.info.run_id)),
    }


def experiment_runs(tracking_uri: str, experiment: str, history_key: str = HISTORY_KEY) -> dict:
    """``{"experiment_id", "artifact_location", "runs": [run_record, ...]}`` (oldest first);
    an experiment that does not exist gives no runs and ``experiment_id`` None."""
    client = _client(tracking_uri)
    exp = client.get_experiment_by_name(experiment)
    if exp is None:
        return {"experiment_id": None, "artifact_location": None, "runs": []}
    runs, token = [], None
    while True:
        page = client.search_runs([exp.experiment_id], max_results=1000, page_token=token,
                                  order_by=["attributes.start_time ASC"])
        runs.extend(page)
        token = page.token
        if not token:
            break
    return {"experiment_id": exp.experiment_id, "artifact_location": exp.artifact_location,
            "runs": [run_record(client, r, history_key) for r in runs]}


def wait_for_run(tracking_uri: str, experiment: str, run_name: str, status: str = "RUNNING",
                 timeout: float = 120.0, poll: float = 0.2) -> dict:
    """Block until a run named ``run_name`` has ``status``; return its record.

    Raises
    ------
    TimeoutError
        Naming the run and the statuses seen, after ``timeout`` seconds.
    """
    client = _client(tracking_uri)
    deadline = time.monotonic() + timeout
    seen = set()
    while True:
        exp = client.get_experiment_by_name(experiment)
        if exp is not None:
            for run in client.search_runs([exp.experiment_id],
                                          filter_string=f"attributes.run_name = '{run_name}'"):
                seen.add(run.info.status)
                if run.info.status == status:
                    return run_record(client, run)
        if time.monotonic() >= deadline:
            raise TimeoutError(f"no run {run_name!r} with status {status} in experiment {experiment!r} "
                               f"at {tracking_uri} after {timeout:.0f} s (statuses seen: {sorted(seen) or 'none'})")
        time.sleep(poll)
