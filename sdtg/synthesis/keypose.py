"""Step 2 of the paper's synthesis: key poses and the Hermite curve through them.

At the requested style theta, each state's mean ``Z_j Omega`` is a key pose (section II.D).
Its static dimensions (position, rotations) are control points and its dynamic dimensions
(velocities) are the derivatives there: a cubic Hermite curve through them, sampled evenly
in time at the training frame rate.  A position that drifts over a walk (the paper-literal
global root on the floor, ``encoder.drifting_pairs()``) is integrated from its velocity
curve instead, so the synthesised walk advances.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicHermiteSpline, CubicSpline, PchipInterpolator

from sdtg.synthesis.encoder_dims import drifting_pairs
from sdtg.synthesis.result import SynthesisResult

#: How a state's mixture gives its key pose: the heaviest component, or the weighted mean.
KEY_POSE_MODES = ("dominant", "weighted")


def key_poses(model, style: np.ndarray, mode: str = "dominant") -> np.ndarray:
    """Each state's mean pose at ``style``: (N, D).

    ``mode="dominant"`` takes the heaviest component's mean Z_jm Omega; ``"weighted"``
    the weight-averaged mean sum_m w_jm Z_jm Omega.  For the PCA structure the means are
    reconstructed through the principal subspace, as a PCA-first pipeline would.

    Parameters
    ----------
    model : StyleHMM
        Fitted (``means_`` (N, M, D, P+1), ``weights_``).
    style : ndarray (P,)
    mode : {"dominant", "weighted"}

    Returns
    -------
    ndarray (N, D)
    """
    if mode not in KEY_POSE_MODES:
        raise ValueError(f"mode must be 'dominant' or 'weighted'; got {mode!r}")
    omega = np.append(np.asarray(style, dtype=float), 1.0)
    comp = model.means_ @ omega  # (N, M, D)
    if mode == "dominant":
        keys = comp[np.arange(len(comp)), np.argmax(model.weights_, axis=1)]
    else:
        keys = np.einsum("nm,nmd->nd", model.weights_, comp)
    project = getattr(getattr(model, "learner_", None), "project", None)
    if project is not None:
        keys = project(keys)
    return keys


def hermite_frames(keys: np.ndarray, key_times: np.ndarray, frame_times: np.ndarray,
                   static_idx: np.ndarray, velocity_idx: np.ndarray, periodic: bool = False) -> np.ndarray:
    """Frames through the key poses: cubic Hermite on static dims, derivatives from velocities.

    Static dimension ``static_idx[i]`` passes through its key values with slope equal to the
    key value of ``velocity_idx[i]`` (per second); that velocity dimension is then the
    spline's derivative, so the output is self-consistent.  Every other dimension is
    interpolated through its key values: monotonically (PCHIP), or by a periodic cubic
    spline when ``periodic`` (the last key repeats the first), so a looped motion is smooth.

    Parameters
    ----------
    keys : ndarray (K, D)
    key_times : ndarray (K,)
        Seconds, increasing.
    frame_times : ndarray (T,)
        Seconds at which to sample the curve.
    static_idx, velocity_idx : ndarray of int, equal length
    periodic : bool

    Returns
    -------
    ndarray (T, D)
    """
    out = np.empty((len(frame_times), keys.shape[1]))
    if len(key_times) == 1:
        out[:] = keys[0]
        return out
    spline = CubicHermiteSpline(key_times, keys[:, static_idx], keys[:, velocity_idx], axis=0)
    out[:, static_idx] = spline(frame_times)
    out[:, velocity_idx] = spline.derivative()(frame_times)
    rest = np.setdiff1d(np.arange(keys.shape[1]), np.concatenate([static_idx, velocity_idx]))
    if len(rest):
        if periodic and len(key_times) > 2:
            interp = CubicSpline(key_times, keys[:, rest], axis=0, bc_type="periodic")
        else:
            interp = PchipInterpolator(key_times, keys[:, rest], axis=0)
        out[:, rest] = interp(frame_times)
    return out


def synthesize_keypose(model, theta, encoder, path: list[int], one_pass: list[int], dur: np.ndarray,
                       dt: float, mode: str, is_cycle: bool, cyclic: bool) -> SynthesisResult:
    """``synthesize(method="keypose")``: the key poses of ``path`` held ``dur`` frames, joined by
    :func:`hermite_frames`.

    Parameters
    ----------
    model : StyleHMM
    theta : ndarray (P,)
        Checked style.
    encoder : PoseEncoder
    path : list of int
        States visited, in order (a cycle closed on its first state again when ``cyclic``).
    one_pass : list of int
        One pass of the cycle (or the whole path without a cycle).
    dur : ndarray (N,)
        Frames per state.
    dt : float
        Output frame time (s).
    mode : {"dominant", "weighted"}
        :func:`key_poses`.
    is_cycle, cyclic : bool
        The path is a repeated cycle; it is closed on its first key pose so the motion loops.

    Returns
    -------
    SynthesisResult
    """
    keys_all = key_poses(model, theta, mode)
    poses, centres, held = keys_to_frames(keys_all[path], encoder, path, one_pass, dur, dt, is_cycle, cyclic)
    motion = encoder.inverse_transform(poses)
    return SynthesisResult(poses, motion, np.asarray(path), centres, held, dt, theta, keys_all[path])


def keys_to_frames(keys: np.ndarray, encoder, path: list[int], one_pass: list[int], dur: np.ndarray, dt: float,
                   is_cycle: bool, cyclic: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frames through one key pose per visit of ``path`` (:func:`synthesize_keypose`'s curve).

    ``keys`` (len(path), D) need not come from one theta: a style path gives each visit the key
    pose at its own theta (:mod:`sdtg.synthesis.style_path`).

    Returns
    -------
    poses : ndarray (T, D)
    centres : ndarray (len(path),)
        Time (s) of each key pose.
    held : ndarray (len(path),)
        Frames each visit is held.
    """
    held = dur[path]
    # Key pose j sits at the middle of its hold; holds follow each other.
    centres = np.concatenate([[0.0], np.cumsum(0.5 * (held[:-1] + held[1:]))]) * dt
    if is_cycle:
        # Stretch time slightly so one cycle lasts a whole number of frames: every cycle
        # is then sampled at the same phases, and a looped motion has no seam.
        cycle_frames = float(dur[one_pass].sum())
        centres *= max(1, round(cycle_frames)) / cycle_frames
    n_frames = int(np.floor(centres[-1] / dt + 1e-9)) + 1
    frame_times = np.arange(n_frames) * dt
    static_idx, velocity_idx = (np.asarray(a) for a in encoder.velocity_pairs())
    drift_static, drift_velocity = drifting_pairs(encoder)
    keep = ~np.isin(static_idx, drift_static)
    poses = hermite_frames(keys, centres, frame_times, static_idx[keep], velocity_idx[keep],
                           periodic=is_cycle and cyclic)
    if len(drift_static):
        # A drifting position (global root on the floor) follows its velocity, not its means.
        poses[:, drift_static] = keys[0, drift_static] + np.concatenate(
            [np.zeros((1, len(drift_static))), np.cumsum(poses[:-1, drift_velocity] * dt, axis=0)])
    if is_cycle and cyclic and len(poses) > 1:
        poses = poses[:-1]  # the last frame repeats the first: a seamless loop
    if not np.isfinite(poses).all():
        raise ValueError("synthesis produced non-finite poses (check the model parameters)")
    return poses, centres, held
