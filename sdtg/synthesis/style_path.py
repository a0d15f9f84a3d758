"""Style over time: one walk whose theta follows a keyframed path (e.g. a walk that tires).

The paper synthesises at one theta.  Here the state path is the best cycle repeated
``n_cycles`` times, as in :func:`sdtg.synthesis.synthesize`, and the style follows the path's
keyframes (:func:`style_at`, linear between keyframes given in cycles) in one piece, so the style
changes gradually within the walk and there is no seam where keyframes change:

- ``method="keypose"`` (the paper's): each visit's key pose is the state's mean at the theta the
  path has at that visit's time, and one Hermite curve runs through all of them
  (:func:`sdtg.synthesis.keypose.keys_to_frames`);
- ``method="mlpg"``: the maximum-likelihood trajectory with every frame's means at that frame's
  theta, as they are (:func:`sdtg.synthesis.generate.mlpg_along_path`), with the run's side models
  (planted feet, accelerations, floor).

:func:`measure_per_cycle` measures a style along the walk, one window per cycle, to compare with
the requested curve.
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from sdtg.synthesis.durations import StateDurations, expected_durations, state_sequence
from sdtg.synthesis.heading_hold import hold_heading
from sdtg.synthesis.keypose import key_poses, keys_to_frames
from sdtg.synthesis.result import SynthesisResult, check_style
from sdtg.synthesis.state_path import best_path


def style_at(times, thetas, t) -> np.ndarray:
    """The style path at times ``t``: linear between keyframes, constant beyond the first and last.

    Parameters
    ----------
    times : array_like (K,)
        Keyframe times (any unit, here cycles), strictly increasing.
    thetas : array_like (K,) or (K, P)
        Style at each keyframe.
    t : array_like (n,)

    Returns
    -------
    ndarray (n, P)
    """
    times = np.asarray(times, dtype=float)
    th = np.asarray(thetas, dtype=float)
    th = th[:, None] if th.ndim == 1 else th
    if times.ndim != 1 or times.size < 1 or th.shape[0] != times.size:
        raise ValueError(f"times (K,) and thetas (K, P) must have one style per keyframe; got {times.shape} and "
                         f"{np.shape(thetas)}")
    if not (np.isfinite(times).all() and np.isfinite(th).all()) or np.any(np.diff(times) <= 0):
        raise ValueError(f"keyframe times must be finite and strictly increasing, styles finite; got {times.tolist()}")
    t = np.atleast_1d(np.asarray(t, dtype=float))
    return np.column_stack([np.interp(t, times, th[:, p]) for p in range(th.shape[1])])


def synthesize_style_path(model, times, thetas, encoder, *, n_cycles: int, start: int | None = None,
                          durations=None, mode: str = "dominant", cycle: str = "probable",
                          frame_time: float | None = None, method: str = "keypose", contacts=None,
                          contact_sigma: float | None = None, accelerations=None,
                          floor=None, phase_means=None, heading=None) -> SynthesisResult:
    """One walk of ``n_cycles`` gait cycles whose style follows keyframes ``(times[k], thetas[k])``.

    Parameters
    ----------
    model : StyleHMM
        Fitted.
    times : array_like (K,)
        Keyframe times in cycles from the walk's start (0 .. n_cycles), strictly increasing.
    thetas : array_like (K,) or (K, P)
        The style at each keyframe (each checked like :func:`~sdtg.synthesis.synthesize`'s ``style``).
    encoder : PoseEncoder
        The fitted encoder of the training features.
    n_cycles : int
        Gait cycles (repetitions of the best cycle).
    start : int, optional
        Start state (default the most probable first state).
    durations : ndarray (N,) or StateDurations, optional
        Frames per state (default the expected holds ``1 / (1 - a_jj)``); a
        :class:`~sdtg.synthesis.durations.StateDurations` holds each visit for its state's hold
        at the visit's own style (the style at the middle of its hold, found by a fixed point of
        two passes, since the holds move the visits in time).
    mode : {"dominant", "weighted"} (keypose) or {"dominant", "em"} (mlpg)
        keypose: :func:`~sdtg.synthesis.keypose.key_poses`; mlpg: the heaviest component or EM
        over the components.
    cycle : {"probable", "mean"}
        :func:`~sdtg.synthesis.state_path.best_path`.
    frame_time : float, optional
        Output frame time (default the encoder's).
    method : {"keypose", "mlpg"}
        The paper's key poses and Hermite curve, each visit at its own theta; or the ML trajectory
        with each frame's means at the theta of that frame's time (its middle, in cycles).
    contacts, contact_sigma, accelerations, floor, phase_means
        mlpg only: the side models of :func:`~sdtg.synthesis.synthesize`.
    heading : TurningTarget, optional
        Either method: the heading hold of :func:`~sdtg.synthesis.synthesize`, with the target
        at each frame's style.

    Returns
    -------
    SynthesisResult
        ``theta`` is the path's mean style; ``key_poses`` one per visit (each at its own theta).
    """
    from sdtg.synthesis.generate import METHODS, mlpg_along_path

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}; got {method!r}")
    if method == "keypose" and any(x is not None for x in (contacts, accelerations, floor, phase_means)):
        raise ValueError("contacts, accelerations, floor and phase_means shape the ML trajectory: use method='mlpg'")
    if isinstance(n_cycles, bool) or not isinstance(n_cycles, (int, np.integer)) or n_cycles < 1:
        raise ValueError(f"n_cycles must be an integer >= 1; got {n_cycles!r}")
    th = np.asarray(thetas, dtype=float)
    th = th[:, None] if th.ndim == 1 else th
    for k in range(th.shape[0]):
        check_style(model, th[k])
    if start is None:
        start = int(np.argmax(model.startprob_))
    one_pass = best_path(model.transmat_, start, None, cycle=cycle)
    path = one_pass * int(n_cycles)
    dt = float(frame_time or encoder.frame_time_)
    if isinstance(durations, StateDurations):
        if durations.n_states != model.n_states:
            raise ValueError(f"durations (StateDurations) has {durations.n_states} states; the model {model.n_states}")
        held = durations.along(path, np.repeat(th.mean(axis=0, keepdims=True), len(path), axis=0))
        for _ in range(2):       # the visits' styles at their times, their holds at those styles
            held = durations.along(path, style_at(times, th, _cycle_times(np.cumsum(held) - 0.5 * held, held,
                                                                        len(one_pass))))
    else:
        dur = expected_durations(model.transmat_) if durations is None else np.asarray(durations, dtype=float)
        if dur.shape != (model.n_states,) or not np.all(np.isfinite(dur)) or np.any(dur <= 0):
            raise ValueError(f"durations must be {model.n_states} positive finite frame counts; got {dur}")
        held = dur[np.asarray(path)]
    # one cycle's frames (each cycle's own when the holds follow the style; their mean for keypose's curve)
    cycle_frames = float(held.sum()) / int(n_cycles)
    if method == "mlpg":
        # each frame's time in cycles: its middle within its cycle's frames
        n_frames = state_sequence(path, held).size
        frame_theta = style_at(times, th, _cycle_times(np.arange(n_frames) + 0.5, held, len(one_pass)))
        result = mlpg_along_path(model, frame_theta, encoder, path, held, dt, mode=mode, contacts=contacts,
                                 contact_sigma=contact_sigma, accelerations=accelerations, floor=floor,
                                 phase_means=phase_means)
    else:
        # each visit's time in cycles: the middle of its hold within its cycle's frames
        mid = _cycle_times(np.cumsum(held) - 0.5 * held, held, len(one_pass))
        visit_theta = style_at(times, th, mid)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")          # each keyframe was checked above; in between is between them
            keys = np.stack([key_poses(model, visit_theta[v], mode)[j] for v, j in enumerate(path)])
        poses, centres = keys_to_frames(keys, held, encoder, cycle_frames, dt, is_cycle=True, cyclic=False)
        result = SynthesisResult(poses, encoder.inverse_transform(poses), np.asarray(path), centres, held, dt,
                                 visit_theta.mean(axis=0), keys)
    # each cycle's first frame: its own length when the holds follow the style (scaled to the frames made)
    n_out = len(result.poses)
    ends = np.cumsum(held)[len(one_pass) - 1::len(one_pass)] * (n_out / float(held.sum()))
    edges = np.r_[0, np.round(ends).astype(int)]
    edges[-1] = n_out
    result = dataclasses.replace(result, cycle_edges=edges)
    if heading is None:
        return result
    # the target at each output frame's style (its time in cycles, linear within each cycle's own frames)
    frame_cycles = np.interp(np.arange(n_out) + 0.5, edges.astype(float), np.arange(edges.size, dtype=float))
    poses, info = hold_heading(result.poses, encoder, heading, style_at(times, th, frame_cycles), dt)
    return dataclasses.replace(result, poses=poses, motion=encoder.inverse_transform(poses), heading=info)


def _cycle_times(frames, held, per_cycle: int) -> np.ndarray:
    """Times in cycles of frame positions ``frames`` on a path whose entries are held ``held`` frames,
    ``per_cycle`` entries a cycle: linear within each cycle's frames (one cycle's frames / their
    count when every cycle is as long)."""
    bounds = np.r_[0.0, np.cumsum(held)[per_cycle - 1::per_cycle]]
    return np.interp(frames, bounds, np.arange(bounds.size, dtype=float))


def cycle_windows(n_frames: int, n_cycles: int, edges=None) -> list[slice]:
    """``n_cycles`` windows of a walk of ``n_frames`` frames: equal (the last takes the remainder), or
    the cycles' own between ``edges`` (n_cycles + 1 increasing frames from 0 to ``n_frames``, e.g. a
    style path's :attr:`~sdtg.synthesis.SynthesisResult.cycle_edges`)."""
    if edges is None:
        edges = np.round(np.linspace(0, n_frames, n_cycles + 1)).astype(int)
    else:
        edges = np.asarray(edges, dtype=int)
        if edges.shape != (n_cycles + 1,) or edges[0] != 0 or edges[-1] != n_frames or np.any(np.diff(edges) <= 0):
            raise ValueError(f"edges must be {n_cycles + 1} increasing frames from 0 to {n_frames}; got {edges}")
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:])]


def measure_per_cycle(motion, measure, n_cycles: int, edges=None) -> np.ndarray:
    """A style measure of each cycle of a walk: ``measure(window)`` per :func:`cycle_windows` window.

    Parameters
    ----------
    motion : Motion
    measure : callable
        ``Motion -> float`` (e.g. a value of :data:`sdtg.motion.styles.STYLE_MEASURES`).
    n_cycles : int
    edges : array_like of int (n_cycles + 1,), optional
        The cycles' first frames and the walk's end (a style path's ``cycle_edges``: cycles of
        unequal length when the holds follow the style); None = equal windows.

    Returns
    -------
    ndarray (n_cycles,)
    """
    windows = cycle_windows(motion.n_frames, n_cycles, edges)
    return np.array([float(measure(motion.slice(w.start, w.stop))) for w in windows])
