"""One run, wired room by room: config -> data -> encoder -> model -> synthesis -> metrics -> tracking.

:func:`run` reads like that list: the ``data`` group's takes (:mod:`experiments.data`), the
``PoseEncoder``, the ``StyleHMM`` fit (a failed fit is a result), the synthesis along the theta
grid and at the held-out takes' styles, the measures of :mod:`sdtg.metrics` under the metric names
of ``docs/experiments.md`` (:data:`FINAL_METRICS`), and a :class:`RunResult` with the artifacts
that :mod:`experiments.tracking` logs.  Nothing is measured here: every number comes from a
library call.
"""
from __future__ import annotations

import json
import logging
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.data import HELDOUT_KINDS, Dataset, load_dataset
from experiments.calibrated_requests import JOINT_METRICS as JOINT_CALIBRATION_METRICS
from experiments.calibrated_requests import PER_DIMENSION_PREFIXES as CALIBRATION_PREFIXES
from experiments.calibrated_requests import first_measure, run_requests, style_dimensions, train_measured
from experiments.heldout_styles import KIND_METRICS as PLACEMENT_KIND_METRICS
from experiments.heldout_styles import LABEL_METRIC as PLACEMENT_LABEL_METRIC
from experiments.heldout_styles import PER_DIMENSION_PREFIXES as PLACEMENT_PREFIXES
from experiments.heldout_styles import place_heldout, record_placements, take_spread
from experiments.style_path_run import METRICS as STYLE_PATH_METRICS
from experiments.style_path_run import PER_DIMENSION_PREFIXES as STYLE_PATH_PREFIXES
from experiments.style_path_run import run_style_path
from experiments.training_features import FEATURES_ARTIFACT, write_features
from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.cost import peak_rss_mb, reset_peak_rss
from sdtg.metrics.gait_reference import GAIT_KEYS, TRAIN_KEYS, grid_gait
from sdtg.metrics.subspace_ceiling import SUBSPACE_KEYS
from sdtg.metrics.heldout import heldout_motion_errors, style_estimate_errors
from sdtg.metrics.motion_quality import foot_locked, grid_plausibility, motion_quality
from sdtg.metrics.style_control import (interpolation_test, reproduction_test, speed_test, style_measure,
                                        walker_truth_comparison)

log = logging.getLogger(__name__)

#: Held-out metrics also logged per kind of held-out take, as ``<name>/<kind>`` (kinds:
#: :data:`experiments.data.HELDOUT_KINDS`, ``within_style`` and ``other_style``); the plain name stays
#: the figure over every held-out take.
HELDOUT_METRICS = ("heldout_loglik_per_frame", "heldout_dtw_mpjpe_cm", "heldout_style_error",
                   "heldout_style_estimate_error")
HELDOUT_KIND_METRICS = tuple(f"{name}/{kind}" for name in HELDOUT_METRICS for kind in HELDOUT_KINDS)
#: Final metrics a run may log (absent when they cannot exist, e.g. after a failed fit).
FINAL_METRICS = (
    # fit outcome (sdtg.metrics.FitOutcome.as_metrics) and cost
    "outcome_code", "fit_failed", "min_eigenvalue", "condition_number", "failure_iteration",
    "rank_deficiency", "correlation_condition_number", "singular_by_rank", "singular_by_condition",
    "singular_for_lack_of_data", "failure_block_size", "failure_effective_frames",
    "n_empty_reseeds", "ridge_uses", "floor_uses", "covariance_keeps", "unidentified_components",
    # the covariance prior's strength chosen on held-back training frames (structure.shrinkage=auto)
    "shrinkage_chosen",
    "n_iter", "converged", "fit_seconds", "compile_seconds",
    "seconds_per_iter", "peak_memory_mb", "n_train_frames", "n_features", "n_style",
    # training size against the dimension: T / (N M), and that over D (claim 1's control)
    "frames_per_component", "frames_per_component_per_dim",
    # density
    "train_loglik_per_frame", "heldout_loglik_per_frame",
    # motion quality of the synthesised motion (mean over the theta grid) and of the training motion
    "skate_ratio_synth", "slide_speed_cm_s_synth", "skate_ratio_train", "slide_speed_cm_s_train",
    "median_contact_speed_cm_s_synth", "median_contact_speed_cm_s_train",
    "skate_ratio_synth_locked", "median_contact_speed_cm_s_synth_locked",
    "penetration_max_cm", "penetration_mean_cm", "penetration_ratio",
    "penetration_max_cm_train", "penetration_ratio_train", "synth_frames",
    # interpolation (a): style measure of synthesised motion against the linear target
    "interp_mae", "interp_max_error", "interp_relative_error", "interp_r2", "interp_monotone",
    "interp_spearman",
    # forward speed of the synthesised walk against the linear interpolation of the training takes
    "speed_relative_error",
    # theta = training values against their own takes; plausibility of the synthesis
    "reproduce_style_error", "reproduce_dtw_mpjpe_cm", "reproduce_dtw_ratio", "implausible_thetas", "rotation_out_of_range_max",
    # interpolation (c): walker only, against the walker generated at the same knob
    "walker_mpjpe_cm", "walker_style_mae",
    # interpolation (b): held-out takes
    "heldout_dtw_mpjpe_cm", "heldout_style_error", "heldout_style_estimate_error",
    # gait over a long look (sdtg.metrics.gait_reference; mean over the theta grid), the captures' own
    # figures, and the contact thresholds the skate and gait figures used (calibrated or given)
    *GAIT_KEYS, *(f"{k}_train" for k in TRAIN_KEYS),
    # synthesis.heading_hold: the turning per 10 m the model made before the hold corrected it
    "heading_unheld_deg_per_10m",
    # PCA structures: the training takes projected to the subspace, measured against themselves
    *(f"subspace_{k}" for k in SUBSPACE_KEYS),
    "contact_height_cm_used", "contact_speed_m_s_used", "skate_speed_cm_s_used",
    # the same per kind of held-out take
    *HELDOUT_KIND_METRICS,
    # where estimate_style places the held-out takes (experiments.heldout_styles)
    "heldout_style_spearman", "heldout_style_not_placeable", *PLACEMENT_KIND_METRICS, PLACEMENT_LABEL_METRIC,
    # requests in the measure's unit (synthesis.targets) through the calibration, beside raw theta control
    "calibrated_style_error", "uncalibrated_style_error", "calibrated_unreachable",
    # why a request is out of reach: the share of the training range the calibration grid covers, the map's turnover
    "calibration_reach", "calibration_turnover", "calibrated_outside_training_hull", "calibrated_style_error_in_hull",
    # the same requests through maps fitted jointly over the dimensions (synthesis.joint_calibration)
    *JOINT_CALIBRATION_METRICS,
    # P >= 2: the largest cross-effect of a style dimension on another's measure over its direct effect
    "style_cross_effect",
    # synthesis.style_path: the per-cycle style of a walk whose theta follows keyframes, against the requested curve
    *STYLE_PATH_METRICS,
)
#: Per-theta metrics: ``synth_measure/<theta>`` and ``synth_target/<theta>`` (measure units),
#: ``synth_speed/<theta>`` and ``synth_speed_target/<theta>`` (m/s), and every gait figure
#: ``<name>/<theta>`` (:data:`sdtg.metrics.gait_reference.GAIT_KEYS`).
PER_THETA_PREFIXES = ("synth_measure/", "synth_target/", "synth_speed/", "synth_speed_target/",
                      *(f"{k}/" for k in GAIT_KEYS), "heading_unheld_deg_per_10m/")
#: Per-style-dimension metrics (``<prefix><measure>``), e.g. ``heldout_style_spearman/speed``.
PER_DIMENSION_METRIC_PREFIXES = PLACEMENT_PREFIXES + CALIBRATION_PREFIXES + STYLE_PATH_PREFIXES


@dataclass
class RunResult:
    """What one run produced.

    Attributes
    ----------
    metrics : dict of str to float
    tags : dict of str to str
        ``outcome`` and ``outcome_detail`` (the tracking module prefixes them); ``failed_step``
        when a step after the fit crashed (its metrics up to then are kept).
    outcome : sdtg.metrics.FitOutcome
    history : list of dict
        ``StyleHMM.history_``.
    artifact_dir : Path
        Folder of files to log as the run's artifacts.
    params : dict
        Run parameters that are not in the config: the training and held-out takes, their
        labels and theta (``Dataset.run_params``).
    """

    metrics: dict
    tags: dict
    outcome: object
    history: list
    artifact_dir: Path
    params: dict = field(default_factory=dict)


# -- the run: config -> data -> encoder -> model -> synthesis -> metrics -> (tracking) ---------------------

def run(cfg: Mapping, workdir: Path, on_iteration: Callable | None = None,
        dataset: Dataset | None = None, figures_beside: bool = False) -> RunResult:
    """Execute one configured run; fit failures are results, other errors propagate.

    Every step after a successful fit may crash on real data; a crash never discards what was
    measured before it: the run keeps its metrics and names the failed step in the tag
    ``failed_step`` (traceback in ``failed_step.txt``), and the steps after it are skipped.

    Parameters
    ----------
    cfg : mapping
        The resolved configuration as plain containers (``OmegaConf.to_container(resolve=True)``).
    workdir : Path
        Empty folder; artifacts are written under it.
    on_iteration : callable, optional
        ``on_iteration(record, n_frames)`` after every EM history record.
    dataset : Dataset, optional
        Already loaded data (else loaded from ``cfg["data"]``).
    figures_beside : bool
        Draw the figures (``artifacts.plots``) in a forked copy of this process while this one
        measures the synthesis (:class:`experiments.forked.Forked`; Linux), rather than last: a
        single run's wall time, on a free core.  The figures read only the fit and the synthesis,
        which the measurements do not change; the files are the same.  A sweep's job leaves it
        off: its launcher already keeps the cores busy.

    Returns
    -------
    RunResult
    """
    art = Path(workdir) / "artifacts"
    art.mkdir(parents=True, exist_ok=True)
    data = dataset if dataset is not None else load_dataset(cfg["data"])       # data
    enc = _encode(cfg["features"], data)                                       # encoder

    fit = _fit(cfg, enc, on_iteration)                                         # model
    _log_unidentified(fit.model)
    _write_fit(fit, enc, data, art, with_features=cfg["artifacts"]["model"])
    metrics, tags = {**enc.metrics, **fit.metrics}, dict(fit.tags)
    after_fit = _StepsAfterFit(tags, art)
    synthesis, placements = None, None
    if not fit.outcome.failed:
        if cfg["artifacts"]["model"]:
            after_fit.run("model.save", _save_model, fit.model, art)
        held_scores = after_fit.run("score", _score, fit.model, enc, into=metrics)
        # each held-out take's style estimated once: the estimate error below and the placements share it
        spread = (after_fit.run("take spread", take_spread, fit.model, enc.X, enc.thetas, cfg["metrics"],
                                enc.encoder, style_dimensions(data, first_measure(cfg["metrics"]["style_measure"])))
                  if enc.X_held else None)
        placements = after_fit.run("style estimates", place_heldout, fit.model, enc.X_held, data, spread)
        if cfg["metrics"].get("heldout_attribution", False) and enc.X_held:
            after_fit.run("attribution", _attribution, fit.model, enc, data, art)
        synthesis = after_fit.run("synthesis", _synthesise_grid, fit.model, enc, data, cfg, art)   # synthesis
    figures = None
    if cfg["artifacts"]["plots"] and figures_beside:
        import experiments.plots  # noqa: F401  (matplotlib once, before the fork: the copy and the style path share it)
        from experiments.forked import Forked

        figures = Forked(lambda: _plots(cfg, fit, enc, data, synthesis, art))

    thresholds = contact_thresholds(enc.train_decoded, cfg["metrics"])          # metrics
    metrics.update(thresholds_metrics(thresholds))
    metrics.update(_quality(enc.train_decoded, thresholds, TRAIN_QUALITY))
    if not fit.outcome.failed and hasattr(getattr(fit.model, "learner_", None), "project"):
        after_fit.run("subspace ceiling", _subspace_ceiling, fit.model, enc, thresholds, into=metrics)
    if synthesis is not None:
        # the grid is measured before the held-out takes are synthesised: a crash there keeps the grid's metrics
        record = after_fit.run("metrics", _measure_synthesis, synthesis, fit.model, enc, data, cfg, art,
                               into=metrics, thresholds=thresholds, tags=tags)
        if data.heldout and record is not None:
            after_fit.run("synthesis.heldout", _synthesise_heldout, synthesis, fit.model, enc, data, cfg)
            if synthesis.heldout:
                after_fit.run("metrics.heldout", _measure_heldout, synthesis, fit.model, enc, data, cfg, art,
                              record, into=metrics, heldout_loglik=held_scores, placements=placements)
    if synthesis is not None:
        def synthesise(theta):
            return _synthesize(fit.model, theta, enc.encoder, cfg["synthesis"], synthesis.side).motion

        calibration = after_fit.run("calibrated requests", run_requests, synthesise, synthesis, data,
                                    cfg["synthesis"], first_measure(cfg["metrics"]["style_measure"]), art,
                                    into=metrics)
        after_fit.run("style path", run_style_path, fit.model, enc.encoder, data, cfg["synthesis"],
                      style_dimensions(data, first_measure(cfg["metrics"]["style_measure"])), art, into=metrics,
                      plots=cfg["artifacts"]["plots"], bvh=cfg["artifacts"]["bvh"], train_measured=train_measured,
                      calibration=calibration, side=(synthesis.side or _SideModels()).synthesize_kwargs())
    if not fit.outcome.failed and placements is not None:
        after_fit.run("style placement", record_placements, placements, data, art,
                      first_measure(cfg["metrics"]["style_measure"]), into=metrics)
    metrics["peak_memory_mb"] = peak_rss_mb()

    if figures is not None:                                                    # figures, for tracking
        figures.wait()
    elif cfg["artifacts"]["plots"]:
        _plots(cfg, fit, enc, data, synthesis, art)
    return RunResult(metrics, tags, fit.outcome, fit.history, art, data.run_params())


class _StepsAfterFit:
    """Runs the steps after a fit in order: the first that raises is recorded (tag ``failed_step``,
    ``failed_step.txt``) and every later one is skipped, so what was measured before survives."""

    def __init__(self, tags: dict, art: Path):
        self.tags, self.art, self.failed = tags, art, False

    def run(self, step: str, fn: Callable, *args, **kwargs):
        """``fn(*args, **kwargs)``, or None if an earlier step failed or this one raises."""
        if self.failed:
            return None
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 -- recorded, and the fit's metrics survive
            import traceback

            log.exception("step %s failed after a successful fit", step)
            self.tags["failed_step"] = f"{step}: {type(exc).__name__}: {str(exc)[:200]}"
            (self.art / "failed_step.txt").write_text(traceback.format_exc())
            self.failed = True
            return None


# -- encoder ---------------------------------------------------------------------------------------------

@dataclass
class _Encoded:
    """The takes as the model sees them: pose vectors, and back through the encoder."""

    encoder: object
    X: list                 #: training sequences (T_k, D)
    thetas: np.ndarray      #: (K, P)
    X_held: list            #: held-out sequences
    held_thetas: np.ndarray | None
    train_decoded: list     #: training takes through the encoder and back (the synthesis' skeleton)
    held_decoded: list
    metrics: dict
    held_kinds: list = field(default_factory=list)   #: each held-out take's kind (Take.heldout_kind)


def _encode(f: Mapping, data: Dataset) -> _Encoded:
    from sdtg.motion.features import PoseEncoder

    encoder = PoseEncoder(joints=f["joints"], root=f["root"], fps=f["fps"], chart=f.get("chart", "mean"),
                          heading_smoothing=float(f.get("heading_smoothing", 0.0))
                          ).fit([t.motion for t in data.train])
    if f.get("drop_near_constant") is not None or f.get("drop_dependent") is not None:
        from sdtg.motion.reduced_encoder import ReducedPoseEncoder

        encoder = ReducedPoseEncoder(encoder, f.get("drop_near_constant"),
                                     f.get("drop_dependent")).fit([t.motion for t in data.train])
    X = encoder.transform([t.motion for t in data.train])
    thetas = np.stack([t.theta for t in data.train])
    X_held = encoder.transform([t.motion for t in data.heldout]) if data.heldout else []
    held_thetas = np.stack([t.theta for t in data.heldout]) if data.heldout else None
    metrics = {"n_train_frames": int(sum(len(x) for x in X)), "n_features": int(X[0].shape[1]),
               "n_style": int(thetas.shape[1])}
    return _Encoded(encoder, X, thetas, X_held, held_thetas, encoder.inverse_transform(X),
                    encoder.inverse_transform(list(X_held)), metrics, [t.heldout_kind for t in data.heldout])


# -- model -----------------------------------------------------------------------------------------------

@dataclass
class _Fit:
    model: object
    outcome: object         #: sdtg.metrics.FitOutcome
    history: list
    metrics: dict
    tags: dict
    shrinkage: object = None   #: sdtg.model.shrinkage_selection.ShrinkageChoice (structure.shrinkage=auto)


def _structure_options(s: Mapping) -> dict:
    opts = {"variance_floor": float(s["variance_floor"]), "regularization": float(s["regularization"])}
    if s["name"] == "pca":
        opts["n_components"] = s["n_components"]
        if s.get("standardize", False):     # false leaves the options (and saved models) as before
            opts["standardize"] = True
    shrinkage = s.get("shrinkage", 0.0)
    if shrinkage != "auto" and float(shrinkage):     # 0 leaves the options (and saved models) as before
        opts["shrinkage"] = float(shrinkage)
    return opts


def _fit_model(model, s: Mapping, X, thetas):
    """``model.fit``, or with ``structure.shrinkage=auto`` the prior's kappa chosen on the last
    ``structure.validation_fraction`` of every training take first (never on held-out takes)."""
    if s.get("shrinkage", 0.0) != "auto":
        model.fit(X, thetas)
        return None
    from sdtg.model.shrinkage_selection import fit_with_chosen_shrinkage

    _, choice = fit_with_chosen_shrinkage(model, X, thetas, grid=s["shrinkage_grid"],
                                          validation_fraction=float(s["validation_fraction"]))
    return choice


def _fit(cfg: Mapping, enc: _Encoded, on_iteration: Callable | None) -> _Fit:
    """Build the configured StyleHMM and fit it; a FitFailure is an outcome, not an error."""
    from sdtg.compiled import kernels_for, load_kernels, take_kernel_seconds
    from sdtg.exceptions import FitFailure
    from sdtg.metrics import classify_fit, em_objective
    from sdtg.model import StyleHMM

    s, h = cfg["structure"], cfg["hmm"]
    n_frames = enc.metrics["n_train_frames"]

    def callback(model, record):
        if on_iteration is not None:
            on_iteration(record, n_frames)

    model = StyleHMM(
        n_states=int(h["n_states"]), n_mix=int(h["n_mix"]), structure=s["name"], n_iter=int(h["n_iter"]),
        tol=float(h["tol"]), random_state=int(h["seed"]), init=h["init"],
        structure_options=_structure_options(s),
        groups=enc.encoder.joint_blocks() if s["block"] == "joint" else None, callback=callback,
        covariance_tying=h.get("covariance_tying", "none"))
    # the numba kernels compile (first run of an install) or load from numba's cache here, not
    # inside the first EM iteration: compile_seconds, apart from fit_seconds (the kernels this run's
    # fit and synthesis use: a keypose run does not compile the ML trajectory's)
    load_kernels(kernels_for((cfg.get("synthesis") or {}).get("method")))
    compile_seconds = take_kernel_seconds()
    if compile_seconds > 1.0:
        log.info("compiled the numba kernels in %.1f s (once per install: numba caches them on disk); "
                 "logged as compile_seconds, apart from fit_seconds", compile_seconds)
    reset_peak_rss()
    failure, choice = None, None
    t0 = time.perf_counter()
    try:
        choice = _fit_model(model, s, enc.X, enc.thetas)
    except FitFailure as exc:
        failure = exc
    metrics = {"fit_seconds": time.perf_counter() - t0, "compile_seconds": compile_seconds}
    # nominal frames per component: what "little data" means in claim 1 (failures also report the
    # effective count of the failing component, which is smaller)
    per_component = n_frames / (int(h["n_states"]) * int(h["n_mix"]))
    metrics.update(frames_per_component=per_component,
                   frames_per_component_per_dim=per_component / enc.metrics["n_features"])
    if choice is not None:
        metrics["shrinkage_chosen"] = choice.shrinkage
    history = list(getattr(model, "history_", []))
    outcome = classify_fit(failure, em_objective(history),
                           int(getattr(model, "n_empty_reseeds_", 0)))
    metrics.update(outcome.as_metrics())
    metrics.update({
        "n_iter": int(getattr(model, "n_iter_", max(len(history) - 1, 0))),
        "converged": float(bool(getattr(model, "converged_", False))),
        "seconds_per_iter": finite_mean([r["seconds"] for r in history[1:]]),
        "ridge_uses": int(getattr(model, "ridge_uses_", 0)),
        "floor_uses": int(getattr(model, "floor_uses_", 0)),
        "covariance_keeps": int(getattr(model, "n_covariance_keeps_", 0)),
    })
    if hasattr(model, "unidentified_components_"):
        metrics["unidentified_components"] = int(model.unidentified_components_)
    tags = {"outcome": outcome.status, "outcome_detail": outcome.detail or outcome.status}
    return _Fit(model, outcome, history, metrics, tags, choice)


def _log_unidentified(model) -> None:
    """Log the components fed by one training style only (their style slope is unidentified)."""
    if not hasattr(model, "unidentified_components_"):
        return
    from sdtg.model.hmm import UNIDENTIFIED_SHARE

    shares = model.component_style_shares_
    for j, m in zip(*np.nonzero(shares.max(axis=-1) > UNIDENTIFIED_SHARE)):
        if model.weights_[j, m] > 0:
            s = int(np.argmax(shares[j, m]))
            log.warning("state %d component %d takes %.0f%% of its weight from style %s only: its style "
                        "slope is unidentified", j, m, 100 * shares[j, m, s],
                        _theta_label(model.style_values_[s]))


def _write_fit(fit: _Fit, enc: _Encoded, data: Dataset, art: Path, with_features: bool) -> None:
    """``outcome.json``, and the data the model was fit to (also after a failed fit: what made it singular)."""
    if with_features:
        write_features(art / FEATURES_ARTIFACT, enc.X, data)
    if hasattr(enc.encoder, "dropped_record"):
        (art / "features_dropped.json").write_text(json.dumps(enc.encoder.dropped_record(), indent=2))
    (art / "outcome.json").write_text(json.dumps(fit.outcome.as_dict(), indent=2, default=str))
    if fit.shrinkage is not None:
        c = fit.shrinkage
        (art / "shrinkage.json").write_text(json.dumps(
            {"chosen": c.shrinkage, "grid": list(c.grid), "validation_loglik_per_frame":
             [None if not np.isfinite(v) else float(v) for v in c.validation_loglik_per_frame],
             "failures": c.failures, "n_fit_frames": c.n_fit_frames,
             "n_validation_frames": c.n_validation_frames}, indent=2))


def _save_model(model, art: Path) -> None:
    (art / "model").mkdir(exist_ok=True)
    model.save(art / "model" / "model")


def _by_kind(kinds, values, name: str, mean=finite_mean) -> dict:
    """``{name/<kind>: mean of values over the takes of that kind}`` for each kind present."""
    out = {}
    for kind in HELDOUT_KINDS:
        picked = [v for k, v in zip(kinds, values) if k == kind]
        if picked:
            out[f"{name}/{kind}"] = mean(picked)
    return out


def _score(model, enc: _Encoded, into: dict) -> list:
    """Log-likelihood per frame of the training and held-out sequences: over every held-out frame
    (``heldout_loglik_per_frame``) and over each kind's frames (``.../within_style``, ...).

    Returns each held-out take's log-likelihood per frame (empty without held-out takes)."""
    into["train_loglik_per_frame"] = model.score(enc.X, enc.thetas) / enc.metrics["n_train_frames"]
    if not enc.X_held:
        return []
    totals = [float(model.score(x, th)) for x, th in zip(enc.X_held, enc.held_thetas)]
    frames = [len(x) for x in enc.X_held]
    into["heldout_loglik_per_frame"] = sum(totals) / sum(frames)

    def per_frame(pairs):
        return sum(t for t, _ in pairs) / sum(n for _, n in pairs)

    into.update(_by_kind(enc.held_kinds, list(zip(totals, frames)), "heldout_loglik_per_frame", per_frame))
    return [t / n for t, n in zip(totals, frames)]


def _attribution(model, enc: _Encoded, data: Dataset, art: Path) -> None:
    """``heldout_attribution.json``: the held-out log-likelihood per dimension, and the held-out emission of
    covariance variants at the model's own responsibilities (:mod:`sdtg.metrics.density_attribution`)."""
    from experiments.attribution_record import attribution_record

    groups = {}
    for kind in ("within_style", "other_style"):      # data.Take.heldout_kind, where the data set knows it
        idx = [i for i, t in enumerate(data.heldout) if getattr(t, "heldout_kind", None) == kind]
        if idx:
            groups[kind] = idx
    if sorted(i for idx in groups.values() for i in idx) != list(range(len(data.heldout))) or len(groups) > 1:
        groups = {"all": list(range(len(data.heldout))), **groups}   # (not twice when one kind is all of them)
    record = attribution_record(model, enc.X, enc.thetas, enc.X_held, enc.held_thetas,
                                [t.name for t in data.heldout], enc.encoder, groups)
    (art / "heldout_attribution.json").write_text(json.dumps(record, indent=1))


# -- synthesis -------------------------------------------------------------------------------------------

@dataclass
class _Synthesis:
    grid: list              #: the theta grid, each (P,)
    motions: list           #: the synthesis at each grid theta
    heldout: list           #: the synthesis at each held-out take's theta
    labels: list            #: "theta = <theta>" per grid theta
    side: object = None      #: the side models (_SideModels: planted feet, ...), reused for the held-out takes
    headings: list = field(default_factory=list)   #: per grid theta, the heading hold's record (or None)


def _theta_label(theta) -> str:
    values = np.atleast_1d(np.asarray(theta, dtype=float))
    return ",".join(f"{v:g}" for v in values)


def _thetas(grid, n_style: int) -> list[np.ndarray]:
    return [np.atleast_1d(np.asarray(t, dtype=float)).reshape(n_style) for t in grid]


@dataclass
class _SideModels:
    """What synthesis learns beside the HMM from the training takes (each None when not asked for)."""

    contacts: object = None        #: StateContacts (synthesis.planted_feet, mlpg and keypose)
    accelerations: object = None   #: StateAccelerations (synthesis.accelerations, mlpg)
    floor: object = None           #: FloorLevels (synthesis.floor: mlpg; keypose with planted feet)
    phase_keys: object = None      #: PhaseKeyPoses (synthesis.keypose_phase_bins > 0, keypose)
    phase_means: object = None     #: PhaseMeans (synthesis.mean_phase_bins > 0, mlpg)
    heading: object = None         #: TurningTarget (synthesis.heading_hold, heading root)

    def synthesize_kwargs(self) -> dict:
        return {"contacts": self.contacts, "accelerations": self.accelerations, "floor": self.floor,
                "phase_keys": self.phase_keys, "phase_means": self.phase_means, "heading": self.heading}


def _synthesize(model, theta, encoder, scfg: Mapping, side: _SideModels | None = None):
    """:func:`sdtg.synthesis.synthesize` with state holds capped at ``max_state_frames``, and the
    side models ``side`` learned by :func:`_side_models`."""
    from sdtg.synthesis import ExtrapolationWarning, expected_durations, synthesize

    durations = np.minimum(expected_durations(model.transmat_), float(scfg["max_state_frames"]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)   # held-out styles may lie outside
        return synthesize(model, theta, encoder, n_cycles=int(scfg["n_cycles"]), durations=durations,
                          mode=scfg["mixture"], method=scfg.get("method", "keypose"),
                          contact_sigma=float(scfg.get("planted_sigma_m_s", 0.02)),
                          cycle=scfg.get("cycle", "probable"), keypose_tangents=scfg.get("keypose_tangents", "velocity"),
                          planted_blend=scfg.get("keypose_planted_blend", "swing"),
                          planted_blend_frames=int(scfg.get("keypose_planted_blend_frames", 4)),
                          planted_anchor=scfg.get("keypose_planted_anchor", "landing"),
                          **(side or _SideModels()).synthesize_kwargs())


def _side_models(model, enc: _Encoded, data: Dataset, cfg: Mapping, art: Path) -> _SideModels:
    """The side models the synthesis options ask for, learned on the training takes along their Viterbi
    paths; the ML trajectory's (accelerations, phase means) apply to ``method=mlpg`` only, the phase key
    poses to ``method=keypose`` only (the other method ignores them); planted feet to both (keypose: pinned
    by IK after the curve, at the floor levels' contact height with ``synthesis.floor``)."""
    from sdtg.motion.contact import HEIGHT_THRESHOLD_M, SPEED_THRESHOLD_M_S

    scfg, mcfg = cfg["synthesis"], cfg["metrics"]
    method = scfg.get("method", "keypose")
    side = _SideModels()
    train_motions = [t.motion for t in data.train]
    # the contact detector's thresholds as set by hand, else its fixed defaults (a metric calibrated per
    # run, metrics.contact_height_cm = null, does not change what the synthesis learns)
    height, speed = mcfg.get("contact_height_cm"), mcfg.get("contact_speed_m_s")
    detector = {"height_threshold": HEIGHT_THRESHOLD_M if height is None else height / 100.0,
                "speed_threshold": SPEED_THRESHOLD_M_S if speed is None else speed}
    # the least frames per part of a state's hold, alike for the three side models' parts (0: B parts always)
    min_part_frames = float(scfg.get("min_part_frames", 0))
    # one side model's own spacing (null: min_part_frames), to tell which model a short hold's parts hurt
    own_part = {k: min_part_frames if scfg.get(f"{k}_min_part_frames") is None else float(scfg[f"{k}_min_part_frames"])
                for k in ("mean_phase", "accelerations")}
    if scfg.get("planted_feet", False):
        from sdtg.synthesis import StateContacts

        side.contacts = StateContacts.learn(model, enc.encoder, train_motions, enc.thetas,
                                            phase_bins=int(scfg.get("planted_phase_bins", 3)),
                                            by_style=bool(scfg.get("planted_by_style", False)),
                                            min_part_frames=min_part_frames, **detector)
        (art / "state_contacts.json").write_text(json.dumps(side.contacts.to_dict(), indent=2))
    if method == "mlpg" and scfg.get("accelerations", False):
        from sdtg.synthesis import StateAccelerations

        side.accelerations = StateAccelerations.learn(model, enc.encoder, enc.X, enc.thetas,
                                                      phase_bins=int(scfg.get("accelerations_phase_bins", 3)),
                                                      min_part_frames=own_part["accelerations"])
    # keypose: the floor levels give the planted ankles' height, so only with planted feet
    if scfg.get("floor", False) and (method == "mlpg" or scfg.get("planted_feet", False)):
        from sdtg.synthesis import FloorLevels

        side.floor = FloorLevels.learn(enc.encoder, train_motions, **detector)
        (art / "floor_levels.json").write_text(json.dumps(side.floor.to_dict(), indent=2))
    if method == "mlpg" and int(scfg.get("mean_phase_bins", 0)) > 0:
        from sdtg.synthesis import PhaseMeans

        side.phase_means = PhaseMeans.learn(model, enc.X, enc.thetas, phase_bins=int(scfg["mean_phase_bins"]),
                                            interpolate=bool(scfg.get("mean_phase_interpolate", False)),
                                            passes_only=bool(scfg.get("mean_phase_passes", False)),
                                            context=bool(scfg.get("mean_phase_context", False)),
                                            min_part_frames=own_part["mean_phase"])
    if method == "keypose" and int(scfg.get("keypose_phase_bins", 0)) > 0:
        from sdtg.synthesis import PhaseKeyPoses

        side.phase_keys = PhaseKeyPoses.learn(model, enc.X, enc.thetas,
                                              phase_bins=int(scfg["keypose_phase_bins"]),
                                              context=bool(scfg.get("keypose_phase_context", False)),
                                              min_key_frames=float(scfg.get("keypose_min_key_frames", 0)))
    if scfg.get("heading_hold", False):
        from sdtg.synthesis.heading_hold import TurningTarget, heading_dims

        # a global root has no yaw rate to integrate (its heading is absolute): nothing to hold
        if heading_dims(enc.encoder) is not None:
            side.heading = TurningTarget.learn(enc.encoder, enc.X, enc.thetas)
            (art / "turning_target.json").write_text(json.dumps(side.heading.to_dict(), indent=2))
    return side


def _synthesise_grid(model, enc: _Encoded, data: Dataset, cfg: Mapping, art: Path) -> _Synthesis:
    """Motion at every grid theta (written as BVH); the held-out takes' come later (:func:`_synthesise_heldout`)."""
    from sdtg.motion import write_bvh

    scfg = cfg["synthesis"]
    side = _side_models(model, enc, data, cfg, art)
    grid = _thetas(scfg["thetas"], data.n_styles)
    results = [_synthesize(model, th, enc.encoder, scfg, side) for th in grid]
    motions = [r.motion for r in results]
    if cfg["artifacts"]["bvh"]:
        (art / "synth").mkdir(exist_ok=True)
        for th, m in zip(grid, motions):
            write_bvh(m, art / "synth" / f"theta_{_theta_label(th)}.bvh")
    return _Synthesis(grid, motions, [], [f"theta = {_theta_label(th)}" for th in grid], side,
                      [r.heading for r in results])


def _synthesise_heldout(syn: _Synthesis, model, enc: _Encoded, data: Dataset, cfg: Mapping) -> None:
    """Motion at every held-out take's theta, into ``syn.heldout``."""
    # synthesis is deterministic (expected state holds): a held-out take at a grid theta (the walker's
    # walks at the training styles, 0.5) reuses the grid's motion instead of synthesising it again
    done = {np.asarray(th, dtype=float).tobytes(): m for th, m in zip(syn.grid, syn.motions)}
    heldout = []
    for t in data.heldout:
        key = np.asarray(t.theta, dtype=float).reshape(data.n_styles).tobytes()
        if key not in done:
            done[key] = _synthesize(model, t.theta, enc.encoder, cfg["synthesis"], syn.side).motion
        heldout.append(done[key])
    syn.heldout = heldout


# -- metrics ---------------------------------------------------------------------------------------------

#: motion_quality key -> metric name, for the training takes, the synthesis, and the foot-locked synthesis
TRAIN_QUALITY = {"skate_ratio": "skate_ratio_train", "slide_speed_cm_s": "slide_speed_cm_s_train",
                 "median_contact_speed_cm_s": "median_contact_speed_cm_s_train",
                 "penetration_max_cm": "penetration_max_cm_train", "penetration_ratio": "penetration_ratio_train"}
SYNTH_QUALITY = {"skate_ratio": "skate_ratio_synth", "slide_speed_cm_s": "slide_speed_cm_s_synth",
                 "median_contact_speed_cm_s": "median_contact_speed_cm_s_synth",
                 "penetration_max_cm": "penetration_max_cm", "penetration_mean_cm": "penetration_mean_cm",
                 "penetration_ratio": "penetration_ratio"}
LOCKED_QUALITY = {"skate_ratio": "skate_ratio_synth_locked",
                  "median_contact_speed_cm_s": "median_contact_speed_cm_s_synth_locked"}


def _subspace_ceiling(model, enc: _Encoded, thresholds, into: dict) -> None:
    """The training takes projected to a PCA model's subspace, decoded and measured against themselves
    (``subspace_*``, :func:`sdtg.metrics.subspace_ceiling.subspace_gait`): the foot detail the subspace keeps."""
    from sdtg.metrics.subspace_ceiling import subspace_gait

    into.update(subspace_gait(model.learner_, enc.encoder, enc.X, enc.train_decoded, thresholds))


def contact_thresholds(captures, mcfg: Mapping):
    """The run's contact height, detector speed bound and skate speed: calibrated on the captures
    (:func:`sdtg.motion.contact.calibrate_contact_thresholds`) where ``metrics.contact_height_cm``,
    ``metrics.contact_speed_m_s`` or ``metrics.skate_speed_m_s`` is null, fixed by hand where set."""
    from sdtg.motion.contact import SPEED_THRESHOLD_M_S, calibrate_contact_thresholds

    height, speed, skate = (mcfg.get(k) for k in ("contact_height_cm", "contact_speed_m_s", "skate_speed_m_s"))
    calibrated = calibrate_contact_thresholds(captures, speed_m_s=SPEED_THRESHOLD_M_S if speed is None else speed)
    return calibrated.replace(height_m=None if height is None else height / 100.0,
                              speed_m_s=None if speed is None else speed, skate_speed_m_s=skate)


def thresholds_metrics(thresholds) -> dict:
    return {"contact_height_cm_used": 100.0 * thresholds.height_m, "contact_speed_m_s_used": thresholds.speed_m_s,
            "skate_speed_cm_s_used": 100.0 * thresholds.skate_speed_m_s}


def _quality(motions, thresholds, names: Mapping) -> dict:
    q = motion_quality(motions, thresholds=thresholds)
    return {name: q[key] for key, name in names.items()}


def _per_theta(prefix: str, grid, values) -> dict:
    # a metric name may not hold a comma (MLflow): P > 1 thetas are joined by '_' there, e.g. synth_measure/0_0.5
    return {f"{prefix}{_theta_label(th).replace(',', '_')}": float(v) for th, v in zip(grid, values)}


def _gait_metrics(grid, gait: list, reference) -> dict:
    """Every gait figure per theta (``<name>/<theta>``) and its mean over the grid, and the captures'."""
    out = {}
    for key in GAIT_KEYS:
        values = [g[key] for g in gait]
        out.update(_per_theta(f"{key}/", grid, values))
        out[key] = finite_mean(values)
    out.update(reference.train_metrics())
    return out


def _plain(x):
    """json default: numpy arrays and scalars as lists and floats."""
    return x.tolist() if hasattr(x, "tolist") else float(x)


def _measure_synthesis(syn: _Synthesis, model, enc: _Encoded, data: Dataset, cfg: Mapping, art: Path,
                       into: dict, thresholds=None, tags: dict | None = None) -> dict:
    """The metrics of the grid's synthesis (sdtg.metrics) into ``into``, each as soon as it is known (a
    later crash keeps them), the records ``synthesis.json`` (returned for :func:`_measure_heldout` to
    complete) and ``gait.json``, and the tag ``refused_ratios`` into ``tags`` (when given).
    ``thresholds``: the run's contact thresholds (:func:`contact_thresholds` of the training takes
    when None)."""
    mcfg = cfg["metrics"]
    thresholds = contact_thresholds(enc.train_decoded, mcfg) if thresholds is None else thresholds
    tags = {} if tags is None else tags
    measure, band, grid, motions = first_measure(mcfg["style_measure"]), mcfg["dtw_band"], syn.grid, syn.motions
    into.update(_quality(motions, thresholds, SYNTH_QUALITY))
    into["synth_frames"] = finite_mean([m.n_frames for m in motions])
    if cfg["synthesis"].get("foot_lock", False):
        # cleanup measured beside the raw synthesis, which stays the reported default
        into.update(_quality([foot_locked(m) for m in motions], thresholds, LOCKED_QUALITY))
    synth_measure = [style_measure(measure, m) for m in motions]
    into.update(_per_theta("synth_measure/", grid, synth_measure))
    record = {"thetas": [th.tolist() for th in grid], "measure": measure, "synth_measure": synth_measure}

    # (a) the paper's test: the measure against the linear interpolation of the training takes.
    train_measure = [style_measure(measure, t.motion) for t in data.train]
    interp = interpolation_test(grid, synth_measure, enc.thetas, train_measure)
    if interp is not None:
        into.update(interp.as_metrics())
        into.update(_per_theta("synth_target/", grid, interp.target))
        record.update(target=[float(v) for v in interp.target], train_theta=list(interp.train_theta),
                      train_measure=list(interp.train_measure))
    # forward speed against the training takes' line, and theta = the training ends against their takes
    speeds = [style_measure("speed", m) for m in motions]
    record["synth_speed"] = speeds
    into.update(_per_theta("synth_speed/", grid, speeds))
    speed = speed_test(grid, speeds, enc.thetas, [style_measure("speed", t.motion) for t in data.train])
    if speed is not None:
        into.update(_per_theta("synth_speed_target/", grid, speed.target))
        into.update(speed.as_metrics())
        record["synth_speed_target"] = speed.target.tolist()
    into.update(reproduction_test(grid, motions, enc.thetas, train_measure, enc.train_decoded, measure, band))
    # gait over the long look: per theta and their mean, the captures' own figures, and the
    # reasons of every refused ratio (gait.json; tag refused_ratios)
    gait, reference = grid_gait(motions, enc.train_decoded, None if speed is None else speed.target, thresholds)
    into.update(_gait_metrics(grid, gait, reference))
    if any(h is not None for h in syn.headings):
        unheld = [abs(h["turning_deg_per_10m_model"]) for h in syn.headings]
        into.update(_per_theta("heading_unheld_deg_per_10m/", grid, unheld))
        into["heading_unheld_deg_per_10m"] = finite_mean(unheld)
    refused = sorted({why for g in gait for why in g["refused"]})
    if refused:
        tags["refused_ratios"] = "; ".join(refused)[:500]
    (art / "gait.json").write_text(json.dumps({"thetas": [th.tolist() for th in grid], "motions": gait,
                                               "captures": reference.to_dict(), "heading_hold": syn.headings},
                                              indent=2, default=_plain))
    plausible, checks = grid_plausibility(motions, enc.train_decoded, gait)
    into.update(plausible)
    record["plausibility"] = checks

    # (c) walker: exact truth at every grid theta.
    if data.kind == "walker":
        truths = [enc.encoder.inverse_transform(enc.encoder.transform(data.walker_truth(th))) for th in grid]
        walker, truth_measure = walker_truth_comparison(motions, truths, synth_measure, measure, band)
        into.update(walker)
        record["walker_truth_measure"] = truth_measure

    (art / "synthesis.json").write_text(json.dumps(record, indent=2, default=float))
    return record


def _measure_heldout(syn: _Synthesis, model, enc: _Encoded, data: Dataset, cfg: Mapping, art: Path,
                     record: dict, into: dict, placements: list, heldout_loglik=None) -> None:
    """(b) held-out takes: synthesised at their style, compared after DTW and by style measure, and the
    model's estimate of their style, into ``into`` and the per-take entries of ``synthesis.json``
    (with ``heldout_loglik``, each held-out take's log-likelihood per frame).  The estimates are those of
    ``placements`` (:func:`experiments.heldout_styles.place_heldout` of the same takes), not made again."""
    measure, band = first_measure(cfg["metrics"]["style_measure"]), cfg["metrics"]["dtw_band"]
    if data.heldout:
        motion_errors = heldout_motion_errors(syn.heldout, enc.held_decoded, [t.motion for t in data.heldout],
                                              measure, band)
        into.update({k: motion_errors[k] for k in ("heldout_dtw_mpjpe_cm", "heldout_style_error")})
        into.update(_by_kind(enc.held_kinds, motion_errors["dtw_mpjpe_cm"], "heldout_dtw_mpjpe_cm"))
        into.update(_by_kind(enc.held_kinds, motion_errors["style_error"], "heldout_style_error"))
        # the placements' estimates (place_heldout logged their warnings, each with its take's name)
        estimates = style_estimate_errors(model, enc.X_held, enc.held_thetas, [t.name for t in data.heldout],
                                          theta_hats=[pl.theta_hat for pl in placements])
        into["heldout_style_estimate_error"] = estimates["heldout_style_estimate_error"]
        into.update(_by_kind(enc.held_kinds, estimates["style_estimate_error"], "heldout_style_estimate_error"))
        lls = list(heldout_loglik) if heldout_loglik else [None] * len(data.heldout)
        record["heldout"] = [{"name": t.name, "kind": t.heldout_kind, "theta": t.theta.tolist(), "dtw_mpjpe_cm": e,
                              "style_error": se, "style_estimate_error": ee, "loglik_per_frame": ll}
                             for t, e, se, ee, ll in zip(data.heldout, motion_errors["dtw_mpjpe_cm"],
                                                         motion_errors["style_error"],
                                                         estimates["style_estimate_error"], lls)]
    (art / "synthesis.json").write_text(json.dumps(record, indent=2, default=float))


# -- figures ---------------------------------------------------------------------------------------------

def _plots(cfg: Mapping, fit: _Fit, enc: _Encoded, data: Dataset, synthesis: _Synthesis | None, art: Path) -> None:
    s, h = cfg["structure"], cfg["hmm"]
    title = f"{s['name']} N={h['n_states']} M={h['n_mix']} seed={h['seed']}"
    if fit.history:
        from experiments.plots import learning_curve

        outcome = fit.outcome
        learning_curve(fit.history, enc.metrics["n_train_frames"], art / "learning_curve.png", title=title,
                       failure="" if not outcome.failed else f"{outcome.status}: {outcome.detail[:120]}")
    if synthesis is not None:
        from experiments.plots import ankle_heights, root_top_view, stick_figures

        stick_figures(synthesis.motions, synthesis.labels, art / "stick_figures.png", title=title)
        # the long look: the run's own synthesis when it has LONG_ENOUGH_CYCLES, else ten cycles, against the training
        # takes as the model saw them (kept joints, its root), each set off from the origin along +Z
        long_labels, long_motions = _long_synthesis(fit.model, enc, cfg, synthesis)
        names = [t.name for t in data.train]
        period = _stride_period(enc.train_decoded)
        cycles = LONG_VIEW_CYCLES if long_motions is not synthesis.motions else int(cfg["synthesis"]["n_cycles"])
        root_top_view(long_motions, long_labels, art / "root_top_view.png", title=f"{title}: {cycles} cycles",
                      training=enc.train_decoded, training_labels=names, period_s=period)
        from sdtg.metrics.gait_reference import fit_gait_reference
        from sdtg.motion.contact import detect_contacts

        reference = fit_gait_reference(enc.train_decoded, contact_thresholds(enc.train_decoded, cfg["metrics"]))
        shown = list(enc.train_decoded) + list(long_motions)
        contacts = [detect_contacts(_ankles(m), m.fps, m.unit, **reference.thresholds.detector_kwargs()) for m in shown]
        ankle_heights(shown, [f"training take {n}" for n in names] + list(long_labels), art / "ankle_heights.png",
                      reference.floor, reference.unit, title=f"{title}: ankle height above the captures' floor "
                      "(shaded: contact; dotted: 1 cm below the floor)", contacts=contacts)


#: Cycles the long root top view shows; a run synthesising at least LONG_ENOUGH_CYCLES is drawn as it is.
LONG_VIEW_CYCLES = 10
LONG_ENOUGH_CYCLES = 8


def _long_synthesis(model, enc: _Encoded, cfg: Mapping, syn: _Synthesis) -> tuple[list, list]:
    """(labels, motions) for the long figures: the run's synthesis if it is long enough, else the grid's
    ends and middle synthesised again at :data:`LONG_VIEW_CYCLES` cycles."""
    scfg = cfg["synthesis"]
    if int(scfg["n_cycles"]) >= LONG_ENOUGH_CYCLES:
        return syn.labels, syn.motions
    picks = sorted({0, len(syn.grid) // 2, len(syn.grid) - 1})
    long_cfg = {**scfg, "n_cycles": LONG_VIEW_CYCLES}
    return ([syn.labels[i] for i in picks],
            [_synthesize(model, syn.grid[i], enc.encoder, long_cfg, syn.side).motion for i in picks])


def _ankles(motion) -> np.ndarray:
    from sdtg.motion.presets import role_map

    roles = role_map(motion.joint_names)
    P = motion.world_positions()
    return P[:, [motion.joint_names.index(roles[r]) for r in ("l_foot", "r_foot")]]


def _stride_period(takes) -> float:
    """The takes' mean gait cycle (s), from their ankles' landings; 1 s when none lands twice."""
    from sdtg.metrics.gait import stride_rates
    from sdtg.motion.contact import detect_contacts

    rates = np.concatenate([stride_rates(detect_contacts(_ankles(t), t.fps, t.unit), t.fps) for t in takes])
    rates = rates[rates > 0]
    return float(1.0 / rates.mean()) if rates.size else 1.0
