"""One run: load data -> encode -> fit -> synthesise at the theta grid -> metrics -> artifacts.

Only library calls and bookkeeping; no tracking here (:mod:`experiments.tracking` logs the
returned :class:`RunResult`).  Metric names are the stable ones listed in
``docs/experiments.md`` (module constant :data:`FINAL_METRICS`).
"""
from __future__ import annotations

import json
import logging
import math
import re
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from experiments.data import Dataset, load_dataset

log = logging.getLogger(__name__)

#: Final metrics a run may log (absent when they cannot exist, e.g. after a failed fit).
FINAL_METRICS = (
    # fit outcome (sdtg.metrics.FitOutcome.as_metrics) and cost
    "outcome_code", "fit_failed", "min_eigenvalue", "condition_number", "failure_iteration",
    "n_empty_reseeds", "ridge_uses", "floor_uses", "covariance_keeps", "unidentified_components",
    "n_iter", "converged", "fit_seconds",
    "seconds_per_iter", "peak_memory_mb", "n_train_frames", "n_features", "n_style",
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
)
#: Per-theta metrics: ``synth_measure/<theta>`` and ``synth_target/<theta>`` (measure units),
#: ``synth_speed/<theta>`` and ``synth_speed_target/<theta>`` (m/s).
PER_THETA_PREFIXES = ("synth_measure/", "synth_target/", "synth_speed/", "synth_speed_target/")
#: Artifact path of the encoded training features (:func:`write_features`, :func:`read_features`).
FEATURES_ARTIFACT = "features/train.npz"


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


@dataclass
class TrainingFeatures:
    """The encoded training sequences a run fitted its model to (artifact :data:`FEATURES_ARTIFACT`).

    Attributes
    ----------
    X : ndarray (T, D)
        Every training sequence's pose vectors, concatenated in training order.
    lengths : ndarray (K,) of int
        Frames per sequence (sums to T).
    theta : ndarray (K, P)
        Each sequence's style vector, as the model saw it.
    names : ndarray (K,) of str
        Take names (``walker[0]``, file names).
    labels : ndarray (K,) of str
        Style labels read from the file names (``""`` where there is none, e.g. the walker).
    style_keys : ndarray (P,) of str
        Names of the style dimensions.
    """

    X: np.ndarray
    lengths: np.ndarray
    theta: np.ndarray
    names: np.ndarray
    labels: np.ndarray
    style_keys: np.ndarray

    def sequences(self) -> list[np.ndarray]:
        """The sequences as the list :meth:`sdtg.model.StyleHMM.fit` was given."""
        return np.split(self.X, np.cumsum(self.lengths)[:-1])


def write_features(path: Path, X, data: Dataset) -> Path:
    """Save the encoded training sequences ``X`` of ``data.train`` as an npz (no pickled objects).

    Arrays: ``X`` (T, D) float64, ``lengths`` (K,), ``theta`` (K, P), ``names``, ``labels`` (K,)
    and ``style_keys`` (P,) as unicode strings (see :class:`TrainingFeatures`).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, X=np.concatenate(X, axis=0).astype(np.float64),
                        lengths=np.array([len(x) for x in X], dtype=np.int64),
                        theta=np.stack([t.theta for t in data.train]).astype(np.float64),
                        names=np.array([t.name for t in data.train], dtype=str),
                        labels=np.array([t.label or "" for t in data.train], dtype=str),
                        style_keys=np.array(list(data.style_keys), dtype=str))
    return path


def read_features(path) -> TrainingFeatures:
    """Load a :func:`write_features` file (``allow_pickle=False``).

    Raises
    ------
    ValueError
        An array is missing or the shapes disagree (file named in the message).
    """
    with np.load(Path(path), allow_pickle=False) as z:
        missing = [k for k in ("X", "lengths", "theta", "names", "labels", "style_keys") if k not in z.files]
        if missing:
            raise ValueError(f"{path}: training-features file lacks array(s) {missing}; found {z.files}")
        f = TrainingFeatures(z["X"], z["lengths"].astype(int), z["theta"], z["names"], z["labels"],
                             z["style_keys"])
    K = len(f.lengths)
    if f.X.ndim != 2 or int(f.lengths.sum()) != len(f.X) or f.theta.shape[0] != K or len(f.names) != K:
        raise ValueError(f"{path}: inconsistent training features: X {f.X.shape}, lengths sum "
                         f"{int(f.lengths.sum())} over {K} sequences, theta {f.theta.shape}, {len(f.names)} names")
    return f


# -- peak memory --------------------------------------------------------------------------------------

def _reset_peak_rss() -> bool:
    """Reset the kernel's peak-RSS mark (VmHWM) of this process; False where not possible."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _peak_rss_mb() -> float:
    """Peak resident memory (MiB): VmHWM since the last reset, else the process lifetime peak."""
    try:
        m = re.search(r"VmHWM:\s+(\d+)\s+kB", Path("/proc/self/status").read_text())
        if m:
            return int(m.group(1)) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# -- helpers ---------------------------------------------------------------------------------------------

def _theta_label(theta) -> str:
    values = np.atleast_1d(np.asarray(theta, dtype=float))
    return ",".join(f"{v:g}" for v in values)


def _measure(name: str, motion) -> float:
    """A style measure that may not exist for a degenerate motion (NaN then)."""
    from sdtg.motion.styles import STYLE_MEASURES

    try:
        return float(STYLE_MEASURES[name](motion))
    except (ValueError, FloatingPointError, IndexError):
        return math.nan


def _mean(values) -> float:
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    return float(a.mean()) if a.size else math.nan


def _structure_options(s: Mapping) -> dict:
    opts = {"variance_floor": float(s["variance_floor"]), "regularization": float(s["regularization"])}
    if s["name"] == "pca":
        opts["n_components"] = s["n_components"]
    return opts


def _thetas(grid, n_style: int) -> list[np.ndarray]:
    return [np.atleast_1d(np.asarray(t, dtype=float)).reshape(n_style) for t in grid]


# -- the run ---------------------------------------------------------------------------------------------

def run(cfg: Mapping, workdir: Path, on_iteration: Callable | None = None,
        dataset: Dataset | None = None) -> RunResult:
    """Execute one configured run; fit failures are results, other errors propagate.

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

    Returns
    -------
    RunResult
    """
    from sdtg.exceptions import FitFailure
    from sdtg.metrics import classify_fit
    from sdtg.model import StyleHMM
    from sdtg.motion.features import PoseEncoder

    workdir = Path(workdir)
    art = workdir / "artifacts"
    art.mkdir(parents=True, exist_ok=True)
    data = dataset if dataset is not None else load_dataset(cfg["data"])
    f, s, h = cfg["features"], cfg["structure"], cfg["hmm"]

    encoder = PoseEncoder(joints=f["joints"], root=f["root"], fps=f["fps"],
                          chart=f.get("chart", "mean")).fit([t.motion for t in data.train])
    X = encoder.transform([t.motion for t in data.train])
    thetas = np.stack([t.theta for t in data.train])
    X_held = encoder.transform([t.motion for t in data.heldout]) if data.heldout else []
    n_frames = int(sum(len(x) for x in X))
    metrics = {"n_train_frames": n_frames, "n_features": int(X[0].shape[1]), "n_style": int(thetas.shape[1])}

    def callback(model, record):
        if on_iteration is not None:
            on_iteration(record, n_frames)

    model = StyleHMM(
        n_states=int(h["n_states"]), n_mix=int(h["n_mix"]), structure=s["name"], n_iter=int(h["n_iter"]),
        tol=float(h["tol"]), random_state=int(h["seed"]), init=h["init"],
        structure_options=_structure_options(s),
        groups=encoder.joint_blocks() if s["block"] == "joint" else None, callback=callback,
        covariance_tying=h.get("covariance_tying", "none"))

    _reset_peak_rss()
    failure = None
    t0 = time.perf_counter()
    try:
        model.fit(X, thetas)
    except FitFailure as exc:
        failure = exc
    metrics["fit_seconds"] = time.perf_counter() - t0
    history = list(getattr(model, "history_", []))
    outcome = classify_fit(failure, [r["log_likelihood"] for r in history],
                           int(getattr(model, "n_empty_reseeds_", 0)))
    metrics.update(outcome.as_metrics())
    iter_seconds = [r["seconds"] for r in history[1:]]
    metrics.update({
        "n_iter": int(getattr(model, "n_iter_", max(len(history) - 1, 0))),
        "converged": float(bool(getattr(model, "converged_", False))),
        "seconds_per_iter": _mean(iter_seconds),
        "ridge_uses": int(getattr(model, "ridge_uses_", 0)),
        "floor_uses": int(getattr(model, "floor_uses_", 0)),
        "covariance_keeps": int(getattr(model, "n_covariance_keeps_", 0)),
    })
    if hasattr(model, "unidentified_components_"):
        metrics["unidentified_components"] = int(model.unidentified_components_)
        _log_unidentified(model, data)
    tags = {"outcome": outcome.status, "outcome_detail": outcome.detail or outcome.status}
    if cfg["artifacts"]["model"]:
        # The data the model was fit to (also after a failed fit: what made it singular).
        write_features(art / FEATURES_ARTIFACT, X, data)
    (art / "outcome.json").write_text(json.dumps(outcome.as_dict(), indent=2, default=str))

    # The training motion's own quality, on the same skeleton and frame rate as the synthesis.
    q = _quality(encoder.inverse_transform(X), cfg["metrics"])
    metrics.update({"skate_ratio_train": q["skate_ratio"], "slide_speed_cm_s_train": q["slide_speed_cm_s"],
                    "median_contact_speed_cm_s_train": q["median_contact_speed_cm_s"],
                    "penetration_max_cm_train": q["penetration_max_cm"],
                    "penetration_ratio_train": q["penetration_ratio"]})

    synth_motions, labels = [], []
    if not outcome.failed:
        # Every step after the fit may crash on real data; a crash never discards what the fit
        # measured: the run keeps its metrics and names the failed step in a tag.
        step = "model.save"
        try:
            if cfg["artifacts"]["model"]:
                (art / "model").mkdir(exist_ok=True)
                model.save(art / "model" / "model")
            step = "score"
            metrics["train_loglik_per_frame"] = model.score(X, thetas) / n_frames
            if data.heldout:
                held_thetas = np.stack([t.theta for t in data.heldout])
                metrics["heldout_loglik_per_frame"] = (model.score(X_held, held_thetas)
                                                       / sum(len(x) for x in X_held))
            step = "synthesis"
            synth_metrics, synth_motions, labels = _synthesis_metrics(model, encoder, data, cfg, art, X_held,
                                                                      metrics)
        except Exception as exc:  # noqa: BLE001 -- recorded, and the fit's metrics survive
            import traceback

            log.exception("step %s failed after a successful fit", step)
            tags["failed_step"] = f"{step}: {type(exc).__name__}: {str(exc)[:200]}"
            (art / "failed_step.txt").write_text(traceback.format_exc())
    metrics["peak_memory_mb"] = _peak_rss_mb()

    if cfg["artifacts"]["plots"]:
        title = f"{s['name']} N={h['n_states']} M={h['n_mix']} seed={h['seed']}"
        if history:
            from experiments.plots import learning_curve

            learning_curve(history, n_frames, art / "learning_curve.png", title=title,
                           failure="" if not outcome.failed else f"{outcome.status}: {outcome.detail[:120]}")
        if synth_motions:
            from experiments.plots import root_top_view, stick_figures

            stick_figures(synth_motions, labels, art / "stick_figures.png", title=title)
            # the training takes as the model saw them (kept joints, its root), starting at the origin
            root_top_view(synth_motions, labels, art / "root_top_view.png", title=title,
                          training=encoder.inverse_transform(X), training_labels=[t.name for t in data.train])
    params = data.run_params() if hasattr(data, "run_params") else {}
    return RunResult(metrics, tags, outcome, history, art, params)


def _log_unidentified(model, data: Dataset) -> None:
    """Log the components fed by one training style only (their style slope is unidentified)."""
    from sdtg.model.hmm import UNIDENTIFIED_SHARE

    shares = model.component_style_shares_
    for j, m in zip(*np.nonzero(shares.max(axis=-1) > UNIDENTIFIED_SHARE)):
        if model.weights_[j, m] > 0:
            s = int(np.argmax(shares[j, m]))
            log.warning("state %d component %d takes %.0f%% of its weight from style %s only: its style "
                        "slope is unidentified", j, m, 100 * shares[j, m, s],
                        _theta_label(model.style_values_[s]))


def _quality(motions, mcfg: Mapping) -> dict:
    """Foot skate and penetration of motions (sdtg.metrics): means over motions, max of max depths."""
    from sdtg.metrics import motion_foot_skate, motion_penetration

    skate = [motion_foot_skate(m, contact_height=mcfg["contact_height_cm"] / 100.0,
                               contact_speed=mcfg.get("contact_speed_m_s", 1.5),
                               speed_threshold=mcfg["skate_speed_m_s"]) for m in motions]
    pen = [motion_penetration(m) for m in motions]
    return {"skate_ratio": _mean([k["skate_ratio"] for k in skate]),
            "slide_speed_cm_s": _mean([k["slide_speed_cm_s"] for k in skate]),
            "median_contact_speed_cm_s": _mean([k.get("median_contact_speed_cm_s") for k in skate]),
            "penetration_max_cm": float(np.max([p["max_depth_cm"] for p in pen])),
            "penetration_mean_cm": _mean([p["mean_depth_cm"] for p in pen]),
            "penetration_ratio": _mean([p["penetration_ratio"] for p in pen])}


def _foot_locked(motion):
    """``motion`` with its planted feet pinned (sdtg.motion.footlock, contacts detected on it)."""
    from sdtg.motion.contact import foot_contacts
    from sdtg.motion.footlock import foot_lock

    return foot_lock(motion, foot_contacts(motion, use_toes=False), anchor="mean")


def _synthesize(model, theta, encoder, scfg: Mapping, contacts=None):
    """:func:`sdtg.synthesis.synthesize` with state holds capped at ``max_state_frames``
    (and the states' planted feet, ``contacts``, when ``synthesis.planted_feet``)."""
    from sdtg.synthesis import ExtrapolationWarning, expected_durations, synthesize

    durations = np.minimum(expected_durations(model.transmat_), float(scfg["max_state_frames"]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ExtrapolationWarning)   # held-out styles may lie outside
        return synthesize(model, theta, encoder, n_cycles=int(scfg["n_cycles"]), durations=durations,
                          mode=scfg["mixture"], method=scfg.get("method", "keypose"), contacts=contacts,
                          contact_sigma=float(scfg.get("planted_sigma_m_s", 0.02)),
                          cycle=scfg.get("cycle", "probable"))


def _synthesis_metrics(model, encoder, data: Dataset, cfg: Mapping, art: Path, X_held, into: dict):
    """Synthesis at the theta grid and at held-out styles, and the metrics on it.

    Metrics go into ``into`` as soon as each is known (a later crash keeps them).
    """
    from sdtg.metrics import dtw_mpjpe, interpolation_accuracy
    from sdtg.motion import write_bvh

    scfg, mcfg = cfg["synthesis"], cfg["metrics"]
    measure = mcfg["style_measure"]
    band = mcfg["dtw_band"]
    grid = _thetas(scfg["thetas"], data.n_styles)
    contacts = None
    if scfg.get("planted_feet", False):
        from sdtg.synthesis import StateContacts

        contacts = StateContacts.learn(model, encoder, [t.motion for t in data.train],
                                       np.stack([t.theta for t in data.train]),
                                       height_threshold=mcfg["contact_height_cm"] / 100.0,
                                       speed_threshold=mcfg.get("contact_speed_m_s", 1.5),
                                       phase_bins=int(scfg.get("planted_phase_bins", 3)))
        (art / "state_contacts.json").write_text(json.dumps(contacts.to_dict(), indent=2))
    results = [_synthesize(model, th, encoder, scfg, contacts) for th in grid]
    motions = [r.motion for r in results]
    labels = [f"theta = {_theta_label(th)}" for th in grid]
    q = _quality(motions, mcfg)
    out = into
    out.update({"skate_ratio_synth": q["skate_ratio"], "slide_speed_cm_s_synth": q["slide_speed_cm_s"],
                "median_contact_speed_cm_s_synth": q["median_contact_speed_cm_s"],
                "penetration_max_cm": q["penetration_max_cm"], "penetration_mean_cm": q["penetration_mean_cm"],
                "penetration_ratio": q["penetration_ratio"]})
    out["synth_frames"] = _mean([m.n_frames for m in motions])
    if scfg.get("foot_lock", False):
        # cleanup measured beside the raw synthesis, which stays the reported default
        locked = [_foot_locked(m) for m in motions]
        ql = _quality(locked, mcfg)
        out.update({"skate_ratio_synth_locked": ql["skate_ratio"],
                    "median_contact_speed_cm_s_synth_locked": ql["median_contact_speed_cm_s"]})
    if cfg["artifacts"]["bvh"]:
        (art / "synth").mkdir(exist_ok=True)
        for th, m in zip(grid, motions):
            write_bvh(m, art / "synth" / f"theta_{_theta_label(th)}.bvh")

    record = {"thetas": [th.tolist() for th in grid], "measure": measure,
              "synth_measure": [_measure(measure, m) for m in motions]}
    for th, v in zip(grid, record["synth_measure"]):
        out[f"synth_measure/{_theta_label(th)}"] = v

    # (a) the paper's test: the measure against the linear interpolation of the training takes.
    train_theta = np.array([t.theta[0] for t in data.train]) if data.n_styles == 1 else None
    if train_theta is not None and np.ptp(train_theta) > 0:
        lo, hi = train_theta.min(), train_theta.max()
        m_train = [_measure(measure, t.motion) for t in data.train]
        m0 = _mean([v for v, th in zip(m_train, train_theta) if th == lo])
        m1 = _mean([v for v, th in zip(m_train, train_theta) if th == hi])
        y = np.array(record["synth_measure"])
        th1 = np.array([th[0] for th in grid])
        if np.isfinite(y).all() and np.isfinite([m0, m1]).all():
            acc = interpolation_accuracy(th1, y, (lo, hi), (m0, m1))
            out.update({"interp_mae": acc["mean_abs_error"], "interp_max_error": acc["max_abs_error"],
                        "interp_relative_error": acc["relative_error"], "interp_r2": acc["r2"],
                        "interp_monotone": float(acc["monotone"]), "interp_spearman": acc["spearman_rho"]})
            for th, v in zip(grid, acc["target"]):
                out[f"synth_target/{_theta_label(th)}"] = float(v)
            record.update(target=[float(v) for v in acc["target"]], train_theta=[float(lo), float(hi)],
                          train_measure=[m0, m1])

    out.update(_speed_and_reproduction(grid, motions, encoder, data, band, measure, record))
    out.update(_plausibility(motions, encoder, data, record))

    # (c) walker: exact truth at every grid theta.
    if data.kind == "walker":
        from sdtg.metrics import walker_style_error

        truths = [encoder.inverse_transform(encoder.transform(data.walker_truth(th))) for th in grid]
        out["walker_mpjpe_cm"] = _mean([dtw_mpjpe(m.world_positions(), t.world_positions(), m.unit, band=band)
                                        for m, t in zip(motions, truths)])
        truth_measure = [_measure(measure, t) for t in truths]
        if np.isfinite(truth_measure).all() and np.isfinite(record["synth_measure"]).all():
            err = walker_style_error(np.array(record["synth_measure"])[:, None], np.array(truth_measure)[:, None])
            out["walker_style_mae"] = float(err["mean_abs_error"][0])
        record["walker_truth_measure"] = truth_measure

    # (b) held-out takes: synthesise at their style, compare after DTW and by style measure.
    if data.heldout:
        held_dec = encoder.inverse_transform(list(X_held))
        errs, style_errs, est_errs = [], [], []
        for take, truth in zip(data.heldout, held_dec):
            m = _synthesize(model, take.theta, encoder, scfg, contacts).motion
            errs.append(dtw_mpjpe(m.world_positions(), truth.world_positions(), m.unit, band=band))
            style_errs.append(abs(_measure(measure, m) - _measure(measure, take.motion)))
        out["heldout_dtw_mpjpe_cm"] = _mean(errs)
        out["heldout_style_error"] = _mean(style_errs)
        from sdtg.model.style_estimation import StyleEstimationWarning

        for take, x in zip(data.heldout, X_held):
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always", StyleEstimationWarning)
                theta_hat, _ = model.estimate_style(x)      # the model places the capture on the axis
            for w in caught:
                log.warning("estimate_style on %s: %s", take.name, w.message)
            est_errs.append(float(np.abs(np.atleast_1d(theta_hat) - take.theta).mean()))
        out["heldout_style_estimate_error"] = _mean(est_errs)
        record["heldout"] = [{"name": t.name, "theta": t.theta.tolist(), "dtw_mpjpe_cm": e, "style_error": se,
                              "style_estimate_error": ee}
                             for t, e, se, ee in zip(data.heldout, errs, style_errs, est_errs)]
    (art / "synthesis.json").write_text(json.dumps(record, indent=2, default=float))
    return out, motions, labels


def _speed_and_reproduction(grid, motions, encoder, data: Dataset, band, measure: str, record: dict) -> dict:
    """Forward speed at each theta against the training takes' linear target, and theta = the
    training values against their own takes (style measure, DTW per-joint error)."""
    from sdtg.metrics import dtw_mpjpe

    out = {}
    speeds = [_measure("speed", m) for m in motions]
    record["synth_speed"] = speeds
    for th, v in zip(grid, speeds):
        out[f"synth_speed/{_theta_label(th)}"] = v
    if data.n_styles != 1:
        return out
    train_theta = np.array([t.theta[0] for t in data.train])
    if np.ptp(train_theta) <= 0:
        return out
    lo, hi = train_theta.min(), train_theta.max()
    v_train = np.array([_measure("speed", t.motion) for t in data.train])
    v0, v1 = _mean(v_train[train_theta == lo]), _mean(v_train[train_theta == hi])
    th1 = np.array([th[0] for th in grid])
    target = v0 + (th1 - lo) / (hi - lo) * (v1 - v0)
    for th, v in zip(grid, target):
        out[f"synth_speed_target/{_theta_label(th)}"] = float(v)
    rel = np.abs(np.array(speeds) - target) / np.maximum(np.abs(target), 1e-9)
    if np.isfinite(rel).all():
        out["speed_relative_error"] = float(rel.max())
    record["synth_speed_target"] = target.tolist()
    # theta = lo / hi reproduce their takes
    m_train = np.array([_measure(measure, t.motion) for t in data.train])
    span = abs(_mean(m_train[train_theta == hi]) - _mean(m_train[train_theta == lo]))
    decoded = {end: [encoder.inverse_transform(encoder.transform(t.motion))
                     for t, th in zip(data.train, train_theta) if th == end] for end in (lo, hi)}
    style_errs, dtw_own, dtw_other = [], [], []
    for end, other in ((lo, hi), (hi, lo)):
        i = int(np.argmin(np.abs(th1 - end)))
        if not np.isclose(th1[i], end):
            continue
        style_errs.append(abs(_measure(measure, motions[i]) - _mean([_measure(measure, t) for t in decoded[end]]))
                          / max(span, 1e-12))
        synth = motions[i].world_positions()
        dtw_own.append(_mean([dtw_mpjpe(synth, t.world_positions(), t.unit, band=band) for t in decoded[end]]))
        dtw_other.append(_mean([dtw_mpjpe(synth, t.world_positions(), t.unit, band=band) for t in decoded[other]]))
    if style_errs:
        out["reproduce_style_error"] = float(max(style_errs))
        out["reproduce_dtw_mpjpe_cm"] = _mean(dtw_own)
        # < 1: the motion at a training theta is closer to its own take than to the other end's
        out["reproduce_dtw_ratio"] = float(max(a / b for a, b in zip(dtw_own, dtw_other)))
    return out


def _plausibility(motions, encoder, data: Dataset, record: dict) -> dict:
    """Plausibility of the synthesised motions against the training takes (sdtg.metrics)."""
    try:
        from sdtg.metrics.plausibility import fit_plausibility, plausibility
    except ImportError:  # pragma: no cover -- the module ships with the library
        return {}
    reference = fit_plausibility(encoder.inverse_transform(encoder.transform([t.motion for t in data.train])))
    checks = [plausibility(m, reference) for m in motions]
    record["plausibility"] = [{k: v for k, v in c.items() if np.isscalar(v)} for c in checks]
    return {"implausible_thetas": float(sum(not c["plausible"] for c in checks)),
            "rotation_out_of_range_max": float(max(c["rotation_out_of_range_ratio"] for c in checks))}
