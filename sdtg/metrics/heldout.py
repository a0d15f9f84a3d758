"""Interpolation (b): how well a model does on captured takes it was not trained on.

A held-out take has a known style theta.  The model is judged twice on it: forward, by
synthesising at that theta and comparing the motion with the capture (poses after DTW, and
the style measure); backward, by placing the capture on the style axis
(:meth:`sdtg.model.StyleHMM.estimate_style`) and comparing the estimate with the take's theta.
"""
from __future__ import annotations

import warnings

import numpy as np

from sdtg.metrics.aggregate import finite_mean
from sdtg.metrics.style_control import style_measure


def heldout_motion_errors(synthesised, decoded, captured, measure: str, band: float | None = None) -> dict:
    """The motion synthesised at each held-out take's theta against that take.

    Parameters
    ----------
    synthesised : sequence of Motion (H,)
        The synthesis at each take's theta.
    decoded : sequence of Motion (H,)
        Each take through the model's encoder and back (the skeleton and frame rate of the
        synthesis): the poses compared after DTW.
    captured : sequence of Motion (H,)
        Each take as captured: the style measure compared.
    measure : str
        The style measure's name (:func:`~sdtg.metrics.style_control.style_measure`).
    band : float, optional
        Sakoe-Chiba band of the DTW.

    Returns
    -------
    dict
        ``dtw_mpjpe_cm``: per take, the DTW per-joint error (cm, :func:`sdtg.metrics.dtw_mpjpe`);
        ``style_error``: per take, ``|measure(synthesis) - measure(capture)|`` (measure units);
        ``heldout_dtw_mpjpe_cm`` and ``heldout_style_error``: their means over the takes
        (finite values only).

    Raises
    ------
    ValueError
        The three sequences differ in length.
    """
    from sdtg.metrics.dtw import dtw_mpjpe

    synthesised, decoded, captured = list(synthesised), list(decoded), list(captured)
    if not len(synthesised) == len(decoded) == len(captured):
        raise ValueError(f"synthesised, decoded and captured must hold one motion per take; got "
                         f"{len(synthesised)}, {len(decoded)} and {len(captured)}")
    errs = [dtw_mpjpe(s.world_positions(), d.world_positions(), s.unit, band=band)
            for s, d in zip(synthesised, decoded)]
    style_errs = [abs(style_measure(measure, s) - style_measure(measure, c)) for s, c in zip(synthesised, captured)]
    return {"dtw_mpjpe_cm": errs, "style_error": style_errs,
            "heldout_dtw_mpjpe_cm": finite_mean(errs), "heldout_style_error": finite_mean(style_errs)}


def style_estimate_errors(model, sequences, thetas, names=None, theta_hats=None) -> dict:
    """How far :meth:`~sdtg.model.StyleHMM.estimate_style` places each sequence from its theta.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    sequences : sequence of ndarray (T_h, D)
        The held-out takes encoded as the model was trained (``encoder.transform``).
    thetas : array_like (H, P)
        Each take's style.
    names : sequence of str, optional
        Take names for the warnings (default ``sequence <h>``).
    theta_hats : array_like (H, P), optional
        The estimates already made (e.g. :attr:`sdtg.metrics.style_placement.StylePlacement.theta_hat`
        of the same takes at the same search box): used as they are, so one estimate serves both
        this error and the placements; ``model`` is then not asked and nothing is warned.

    Returns
    -------
    dict
        ``style_estimate_error``: per take, the mean over style dimensions of
        ``|theta_hat - theta|`` (theta units); ``heldout_style_estimate_error``: its mean over
        the takes (finite values only).

    Warns
    -----
    StyleEstimationWarning, and any other warning ``estimate_style`` raises
        Re-issued with the take's name in front (``estimate_style on <name>: <message>``), in
        the category it had, so a caller that logs warnings knows which take each is about.
    """
    sequences = list(sequences)
    thetas = np.asarray(thetas, dtype=float).reshape(len(sequences), -1)
    names = [f"sequence {h}" for h in range(len(sequences))] if names is None else list(names)
    if len(names) != len(sequences):
        raise ValueError(f"names must name every sequence; got {len(names)} names for {len(sequences)} sequences")
    if theta_hats is not None:
        found = np.asarray(theta_hats, dtype=float)
        found = found.reshape(thetas.shape) if found.size == thetas.size else found
        if found.shape != thetas.shape:
            raise ValueError(f"theta_hats must hold one estimate per sequence and dimension {thetas.shape}; got "
                             f"shape {np.shape(theta_hats)}")
        errs = [float(np.abs(h - t).mean()) for h, t in zip(found, thetas)]
        return {"style_estimate_error": errs, "heldout_style_estimate_error": finite_mean(errs)}
    from sdtg.model.style_estimation import StyleEstimationWarning

    errs = []
    for name, x, theta in zip(names, sequences, thetas):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", StyleEstimationWarning)
            theta_hat, _ = model.estimate_style(x)
        for w in caught:
            warnings.warn(f"estimate_style on {name}: {w.message}", w.category, stacklevel=2)
        errs.append(float(np.abs(np.atleast_1d(theta_hat) - theta).mean()))
    return {"style_estimate_error": errs, "heldout_style_estimate_error": finite_mean(errs)}
