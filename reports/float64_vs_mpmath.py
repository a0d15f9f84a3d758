"""Claim 5's evidence, computed at build time: float64 log-space against mpmath, and the unscaled underflow.

The experiment runs do not log this comparison, so the report computes it from the run
artifacts (the fitted models) with the library's referee, :mod:`sdtg.model.reference`:

1. draw a long sequence (``n_frames`` poses) from a tracked model at a style value
   (``StyleHMM.sample`` with a fixed seed, so the report is reproducible);
2. its per-frame log-emissions log b_j(x_t) from the public emission functions of
   :mod:`sdtg.model.emissions`;
3. log P(X) three ways: the library's float64 log-space forward pass (``StyleHMM.score``),
   the same linear-space recursion in ``dps``-digit mpmath arithmetic
   (:func:`~sdtg.model.reference.forward_loglik_mpmath`), and the textbook unscaled
   float64 recursion (:func:`~sdtg.model.reference.naive_forward_float64`), which
   underflows -- the reason the paper used the MAPM library.

The report states that these numbers are computed when the report is built, not read from
a run.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Frames of the sequence each model is scored on.
N_FRAMES = 1000
#: Working precision of the mpmath referee (decimal digits).
MPMATH_DPS = 50
#: Seed of the sequence drawn from each model.
SAMPLE_SEED = 0


@dataclass(frozen=True)
class Float64Check:
    """One model's float64-vs-mpmath comparison.

    Attributes
    ----------
    run_id : str
        Run whose model was scored.
    n_frames : int
    style : float
        Style value the sequence was drawn at (first style dimension).
    loglik_float64 : float
        ``StyleHMM.score`` (log-space float64 forward pass).
    loglik_mpmath : float
        mpmath reference at :data:`MPMATH_DPS` digits, rounded to float.
    abs_error, rel_error : float
        ``|float64 - mpmath|`` and that over ``|mpmath|``.
    naive_likelihood : float
        P(X) by the unscaled float64 recursion (0.0 when it underflows, inf or NaN when
        it overflows).
    """

    run_id: str
    n_frames: int
    style: float
    loglik_float64: float
    loglik_mpmath: float
    abs_error: float
    rel_error: float
    naive_likelihood: float

    @property
    def naive_failure(self) -> str:
        """How the unscaled recursion failed: ``underflow``, ``overflow``, or ``""`` (it did not)."""
        v = self.naive_likelihood
        if v == 0.0:
            return "underflow"
        if not math.isfinite(v):
            return "overflow"
        return ""


def check_float64(model, run_id: str = "", n_frames: int = N_FRAMES, style=None, seed: int = SAMPLE_SEED,
                  dps: int = MPMATH_DPS, X=None) -> Float64Check:
    """Compare the float64 log-space log-likelihood of a sequence with the mpmath reference.

    Parameters
    ----------
    model : sdtg.model.StyleHMM
        A fitted model (e.g. loaded from a run's ``model/model`` artifact).
    run_id : str
        Recorded with the result.
    n_frames : int
        Length of the sequence drawn from the model (ignored when ``X`` is given).
    style : float or array (P,), optional
        Style value; default the middle of [0, 1] in every style dimension.
    seed : int
        Seed of the draw.
    dps : int
        mpmath working precision.
    X : ndarray (T, D), optional
        Score this sequence instead of drawing one.

    Returns
    -------
    Float64Check
    """
    from sdtg.model import emissions as em
    from sdtg.model.reference import forward_loglik_mpmath, naive_forward_float64

    P = int(model.n_style_)
    theta = np.full(P, 0.5) if style is None else np.atleast_1d(np.asarray(style, dtype=float)).reshape(P)
    if X is None:
        X, _ = model.sample(int(n_frames), theta, random_state=seed)
    X = np.asarray(X, dtype=float)
    omega = np.broadcast_to(em.style_design(theta[None, :])[0], (len(X), P + 1))
    log_b = em.mixture_log_likelihoods(
        em.component_log_likelihoods(X, omega, model.weights_, model.means_, model.covariances_))
    ll64 = float(model.score(X, theta))
    llmp = float(forward_loglik_mpmath(model.startprob_, model.transmat_, log_b, dps=dps))
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):   # leaving the range is the point
        naive = float(naive_forward_float64(model.startprob_, model.transmat_, log_b))
    abs_err = abs(ll64 - llmp)
    rel = abs_err / abs(llmp) if llmp != 0 and math.isfinite(llmp) else math.nan
    return Float64Check(run_id, len(X), float(theta[0]) if P else math.nan, ll64, llmp, abs_err, rel, naive)
