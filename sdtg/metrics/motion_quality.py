"""Physical quality of a set of motions: foot skate, body penetration, plausibility.

Each function summarises motions (say the syntheses along a theta grid, or the training
takes) by one number per quality, so a synthesis can be read beside the captures it learned
from: means over motions of :func:`~sdtg.metrics.skate.motion_foot_skate` and
:func:`~sdtg.metrics.penetration.motion_penetration` (the deepest penetration is the maximum
over motions), and how many motions leave the training takes' joint ranges
(:func:`~sdtg.metrics.plausibility.plausibility`).  DESIGN section 5 defines the measures.
"""
from __future__ import annotations

import numpy as np

from sdtg.metrics.aggregate import finite_mean

#: The keys of :func:`motion_quality`, in its order.
QUALITY_KEYS = ("skate_ratio", "slide_speed_cm_s", "median_contact_speed_cm_s",
                "penetration_max_cm", "penetration_mean_cm", "penetration_ratio")


def motion_quality(motions, *, contact_height: float | None = None, speed_threshold: float | None = None,
                   contact_speed: float = 1.5, thresholds=None) -> dict:
    """Foot skate and body self-penetration of motions, summarised over them.

    Parameters
    ----------
    motions : sequence of Motion
        At least one; each with foot joints :func:`sdtg.motion.contact.foot_joint_names` finds.
    contact_height : float
        Metres above a foot's own floor below which it may be in contact
        (:func:`~sdtg.metrics.skate.motion_foot_skate`).
    speed_threshold : float
        m/s: a foot in contact moving faster skates (GMD's test, :func:`~sdtg.metrics.skate.foot_skate`).
    contact_speed : float
        m/s, the contact detector's speed bound.
    thresholds : sdtg.motion.contact.ContactThresholds, optional
        The three together (e.g. calibrated on the captures), instead of the three above.

    Returns
    -------
    dict
        ``skate_ratio`` (fraction of contact frame pairs that skate), ``slide_speed_cm_s`` and
        ``median_contact_speed_cm_s`` (cm/s), ``penetration_mean_cm`` and ``penetration_ratio``
        (fraction of frames): means over the motions of the values that exist (NaN when
        none does); ``penetration_max_cm``: the deepest penetration of any motion.

    Raises
    ------
    ValueError
        ``motions`` is empty, or neither ``thresholds`` nor ``contact_height`` and
        ``speed_threshold`` are given.
    """
    from sdtg.metrics.penetration import motion_penetration
    from sdtg.metrics.skate import motion_foot_skate

    motions = list(motions)
    if not motions:
        raise ValueError("motions is empty: motion_quality needs at least one motion to summarise")
    if thresholds is not None:
        options = {"thresholds": thresholds}
    elif contact_height is not None and speed_threshold is not None:
        options = {"contact_height": contact_height, "contact_speed": contact_speed, "speed_threshold": speed_threshold}
    else:
        raise ValueError("motion_quality needs thresholds, or contact_height and speed_threshold")
    skate = [motion_foot_skate(m, **options) for m in motions]
    pen = [motion_penetration(m) for m in motions]
    return {"skate_ratio": finite_mean([k["skate_ratio"] for k in skate]),
            "slide_speed_cm_s": finite_mean([k["slide_speed_cm_s"] for k in skate]),
            "median_contact_speed_cm_s": finite_mean([k.get("median_contact_speed_cm_s") for k in skate]),
            "penetration_max_cm": float(np.max([p["max_depth_cm"] for p in pen])),
            "penetration_mean_cm": finite_mean([p["mean_depth_cm"] for p in pen]),
            "penetration_ratio": finite_mean([p["penetration_ratio"] for p in pen])}


def foot_locked(motion):
    """``motion`` with its planted feet pinned: the cleanup a synthesis may be measured after.

    Contacts are detected on the motion itself (:func:`sdtg.motion.contact.foot_contacts`,
    ankles only), then :func:`sdtg.motion.footlock.foot_lock` pins each contact run at its
    mean ankle position.

    Parameters
    ----------
    motion : Motion

    Returns
    -------
    Motion
    """
    from sdtg.motion.contact import foot_contacts
    from sdtg.motion.footlock import foot_lock

    return foot_lock(motion, foot_contacts(motion, use_toes=False), anchor="mean")


def grid_plausibility(motions, training_motions, gait=None) -> tuple[dict, list[dict]]:
    """Plausibility of motions against the training takes (:mod:`sdtg.metrics.plausibility`).

    Parameters
    ----------
    motions : sequence of Motion
        The motions judged (at least one), e.g. the syntheses along a theta grid.
    training_motions : sequence of Motion
        The takes the reference ranges are fitted on (:func:`~sdtg.metrics.plausibility.fit_plausibility`),
        with the same roles as ``motions`` -- for a synthesis, the takes as the model saw them
        (the encoder's round trip).
    gait : sequence of dict, optional
        Per motion, :func:`sdtg.metrics.gait_reference.compare_gait` against the same takes:
        a motion that glides, stomps, sinks or curves (:func:`~sdtg.metrics.plausibility.gait_checks`)
        is implausible too.

    Returns
    -------
    metrics : dict
        ``implausible_thetas``: how many motions fail a check (a float, as logged);
        ``rotation_out_of_range_max``: the largest fraction of frames with a joint beyond its range.
    checks : list of dict
        Per motion, the scalar entries of :func:`~sdtg.metrics.plausibility.plausibility`'s result,
        with ``failed_checks`` (the pose checks, then the gait checks) and ``reasons`` (check ->
        why, for the gait checks).
    """
    from sdtg.metrics.plausibility import fit_plausibility, gait_checks, plausibility

    motions = list(motions)
    if gait is not None and len(gait) != len(motions):
        raise ValueError(f"gait has {len(gait)} entries for {len(motions)} motions")
    reference = fit_plausibility(training_motions)
    checks = []
    for k, m in enumerate(motions):
        c = plausibility(m, reference)
        failed = gait_checks(gait[k]) if gait is not None else []
        c["failed_checks"] = list(c["failed_checks"]) + [name for name, _ in failed]
        c["reasons"] = dict(failed)
        c["plausible"] = not c["failed_checks"]
        checks.append(c)
    metrics = {"implausible_thetas": float(sum(not c["plausible"] for c in checks)),
               "rotation_out_of_range_max": float(max(c["rotation_out_of_range_ratio"] for c in checks))}
    return metrics, [{k: v for k, v in c.items() if np.isscalar(v) or k in ("failed_checks", "reasons")}
                     for c in checks]
