"""What a researcher sees first in MLflow's UI: a sweep's training runs with its key columns.

MLflow 3.18's UI does not read the experiment tag ``mlflow.experimentKind`` to choose between
its GenAI pages and its Model-training pages: the experiment kind is derived from a *workflow
type* (the "GenAI / Model training" toggle at the top of the side bar), which is the URL's
``workflowType`` parameter (``genai`` or ``machine_learning``), else the browser's remembered
choice (local storage ``mlflow.workflowType``), else GenAI.  (``server/js``: the feature flag that
derives the kind from the workflow type is compiled in as true.)  Nothing on the server side
decides it, so a link can, and only a link can: :func:`runs_url` adds
``workflowType=machine_learning``.

The runs table's columns are a per-browser UI state, except for a *shared view*: an experiment
tag ``mlflow.sharedViewState.<key>`` holding the view's JSON (search filter, order, selected
columns), opened by the URL parameter ``viewStateShareKey=<key>``.  Each sweep publishes two:

- :data:`RUNS_VIEW` (``sdtg-runs``): every job and single run of the experiment, newest first,
  with :data:`KEY_COLUMNS`; the README's dashboard line opens it;
- ``sdtg-sweep-<sweep id>``: the sweep's own runs (reused ones included once it ends), printed
  at the end of the sweep (:func:`sweep_view_key`).

The sweep's parent run gets a description (the run page's "Description", MLflow's
``mlflow.note.content``) linking the report artifact ``report/report.html`` that
``python -m reports.build`` logs on it, and the command that builds it.
"""
from __future__ import annotations

import json
from collections.abc import Sequence

from experiments.tracking import TAG_ROLE, TAG_SWEEP_ID

#: The experiment-tag prefix of MLflow's shared views (UI: ``viewStateShareKey``).
SHARED_VIEW_PREFIX = "mlflow.sharedViewState."
#: Key of the view of every training run of the experiment (the README's link).
RUNS_VIEW = "sdtg-runs"
#: The run tag MLflow shows as a run's description.
DESCRIPTION_TAG = "mlflow.note.content"
#: Where a UI on this host listens by default (``mlflow ui``).
DEFAULT_UI = "http://127.0.0.1:5000"
#: Longest view value written (MLflow stores an experiment tag's value in at most 5000 characters).
MAX_VIEW_CHARS = 5000

#: The runs table's columns of the shared views, in this order after the run's name: what a sweep
#: varies and what it measured first (so they are in view), the takes (Dataset) last.
KEY_COLUMNS = (
    "params.`structure.name`",
    "params.`hmm.seed`",
    "metrics.`heldout_loglik_per_frame`",
    "params.`hmm.n_states`",
    "params.`hmm.n_mix`",
    "params.`synthesis.method`",
    "metrics.`skate_ratio_synth`",
    "metrics.`interp_mae`",
    "metrics.`train_loglik_per_frame`",
    "tags.`sdtg.outcome`",
    "attributes.`Dataset`",
)
#: The param the shared views group runs by.
GROUP_BY = "structure.name"


def sweep_view_key(sweep_id: str) -> str:
    """The shared-view key of one sweep's runs."""
    return f"sdtg-sweep-{sweep_id}"


def _quoted(text: str) -> str:
    return "'" + str(text).replace("'", "\\'") + "'"


def training_runs_filter() -> str:
    """MLflow search filter of every job and single run (sweep parents left out)."""
    return f"tags.`{TAG_ROLE}` != 'sweep'"


def sweep_filter(sweep_id: str, run_ids: Sequence[str] = ()) -> str:
    """MLflow search filter of a sweep's runs: its job runs, or exactly ``run_ids`` when given
    (a resumed sweep also shows the earlier runs it reused)."""
    if run_ids:
        return "attributes.run_id IN (" + ", ".join(_quoted(r) for r in run_ids) + ")"
    return f"tags.`{TAG_SWEEP_ID}` = {_quoted(sweep_id)} AND tags.`{TAG_ROLE}` = 'job'"


def view_state(search_filter: str, columns: Sequence[str] = KEY_COLUMNS, group_by: str | None = GROUP_BY) -> str:
    """The JSON of a shared view: ``search_filter``, newest run first, ``columns`` shown in this
    order (ids as the UI names them: ``params.`hmm.seed```), the runs grouped by the param
    ``group_by`` (groups open, each row showing the group's mean).

    Grouped, the table lists a sweep's job runs flat inside their groups; ungrouped, MLflow
    nests them under their sweep's parent run, collapsed, and a shared view cannot open it
    (``runsExpanded`` is not part of a shared view).
    """
    state = {"searchFilter": search_filter, "orderByKey": "attributes.start_time", "orderByAsc": False,
             "selectedColumns": list(columns), "columnOrder": list(columns)}
    if group_by:
        state["groupBy"] = {"aggregateFunction": "average",
                            "groupByKeys": [{"mode": "param", "groupByData": group_by}]}
    return json.dumps(state, separators=(",", ":"))


def ui_base(tracking_uri: str) -> str:
    """The dashboard's address: an ``http(s)://`` tracking server is its own UI; a local store's
    is ``mlflow ui``'s default, :data:`DEFAULT_UI`."""
    uri = str(tracking_uri)
    if uri.startswith(("http://", "https://")):
        return uri.rstrip("/")
    return DEFAULT_UI


def runs_url(base: str, experiment_id: str, view_key: str | None = None) -> str:
    """The runs page of an experiment in Model-training mode, opening shared view ``view_key``."""
    query = "workflowType=machine_learning" + (f"&viewStateShareKey={view_key}" if view_key else "")
    return f"{base.rstrip('/')}/#/experiments/{experiment_id}/runs?{query}"


def run_url(base: str, experiment_id: str, run_id: str, tail: str = "") -> str:
    """A run's page (``tail``: e.g. ``/artifacts/report/report.html``) in Model-training mode."""
    return f"{base.rstrip('/')}/#/experiments/{experiment_id}/runs/{run_id}{tail}?workflowType=machine_learning"


def publish_view(client, experiment_id: str, key: str, search_filter: str) -> bool:
    """Write shared view ``key`` (:func:`view_state` of ``search_filter``); False when its JSON
    would not fit in an experiment tag (nothing written)."""
    value = view_state(search_filter)
    if len(value) > MAX_VIEW_CHARS:
        return False
    client.set_experiment_tag(experiment_id, SHARED_VIEW_PREFIX + key, value)
    return True


def publish_sweep_views(client, experiment_id: str, sweep_id: str, run_ids: Sequence[str] = ()) -> str:
    """Publish :data:`RUNS_VIEW` and the sweep's view (exactly ``run_ids`` when they fit, else its
    job runs); returns the sweep's view key."""
    publish_view(client, experiment_id, RUNS_VIEW, training_runs_filter())
    key = sweep_view_key(sweep_id)
    if not (run_ids and publish_view(client, experiment_id, key, sweep_filter(sweep_id, run_ids))):
        publish_view(client, experiment_id, key, sweep_filter(sweep_id))
    return key


def sweep_description(base: str, experiment_id: str, sweep_id: str, tracking_uri_shown: str) -> str:
    """The parent run's description (Markdown): where its runs and its report are."""
    report = run_url(base, experiment_id, sweep_id, "/artifacts/report/report.html")
    runs = runs_url(base, experiment_id, sweep_view_key(sweep_id))
    return (f"Sweep `{sweep_id}`: [its training runs with the key columns]({runs}).\n\n"
            f"Report: [`report/report.html`]({report}) among this run's artifacts, once built with "
            f"`python -m reports.build --tracking-uri {tracking_uri_shown} --sweep-id {sweep_id}` "
            "(the summary table is `summary.txt` here already).")
