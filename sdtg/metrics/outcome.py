"""The singularity outcome of an EM fit, as a record and as a loggable code (DESIGN 5).

A failing fit is a result of the ablation, not a crash: the sweep records why a fit
failed (its exception from :mod:`sdtg.exceptions`, or a log-likelihood history that went
wrong without one) and goes on.  :func:`classify_fit` turns either into a
:class:`FitOutcome`.

"Singular" has two meanings here, kept apart (:mod:`sdtg.structure.diagnostics`): a block that
is rank-deficient to working precision (the rank test) and a full-rank block whose condition
number exceeds the bound (the condition test, which depends on the features' units).  A
singular outcome records which test failed, the block's rank deficiency, the condition number
of its correlations and the effective frames of the component, so "singular for lack of data"
(:attr:`FitOutcome.for_lack_of_data`) can be told from a degenerate or ill-scaled feature.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from sdtg.exceptions import FitFailure

#: Status -> integer, for logging the outcome as a metric.  0 and 1 are fits that
#: converged; larger codes are failures ("failed": a FitFailure of no more specific kind).
OUTCOME_CODES = {
    "ok": 0,
    "empty-component": 1,
    "non-monotone": 2,
    "nan": 3,
    "singular": 4,
    "failed": 5,
}

#: Statuses of fits that produced a usable model.
CONVERGED_STATUSES = ("ok", "empty-component")


@dataclass
class FitOutcome:
    """How an EM fit ended.

    Attributes
    ----------
    status : str
        One of :data:`OUTCOME_CODES`: ``"ok"``; ``"empty-component"`` (the fit converged
        but mixture components lost all their responsibility and were re-seeded -- an
        informational status, the model is usable); ``"non-monotone"`` (the
        log-likelihood fell beyond round-off); ``"nan"`` (it became NaN or infinite);
        ``"singular"`` (a covariance block was not positive definite or too
        ill-conditioned); ``"failed"`` (another :class:`~sdtg.exceptions.FitFailure`).
    detail : str
        Human-readable reason (the exception's message, or what the history showed).
    min_eigenvalue, condition_number : float or None
        Of the offending covariance block (``"singular"`` only).
    iteration : int or None
        EM iteration at which the failure showed (for a history: its index in the list).
    structure : str or None
        Covariance structure named by a singular-covariance error.
    n_empty_reseeds : int
        Components re-seeded during the fit.
    singular_test : str or None
        ``"singular"`` only: the test the block failed, one of
        :data:`sdtg.exceptions.SINGULAR_TESTS` (``"rank"``, ``"indefinite"``, ``"condition"``).
    rank_deficiency : int or None
        ``"singular"`` only: the block's size minus its numerical rank (tolerance
        ``k eps lambda_max``).
    correlation_condition_number : float or None
        ``"singular"`` only: the condition number of the block's correlation matrix (free of
        the features' units).
    block_size : int or None
        ``"singular"`` only: the dimensions of the offending block.
    effective_frames : float or None
        ``"singular"`` only: the summed responsibility of the component whose block failed.
    """

    status: str
    detail: str = ""
    min_eigenvalue: float | None = None
    condition_number: float | None = None
    iteration: int | None = None
    structure: str | None = None
    n_empty_reseeds: int = 0
    singular_test: str | None = None
    rank_deficiency: int | None = None
    correlation_condition_number: float | None = None
    block_size: int | None = None
    effective_frames: float | None = None

    def __post_init__(self):
        if self.status not in OUTCOME_CODES:
            raise ValueError(f"status must be one of {list(OUTCOME_CODES)}; got {self.status!r}")

    @property
    def for_lack_of_data(self) -> bool | None:
        """Singular for lack of data: the rank test failed on a block of more dimensions than the
        component's effective frames.  None when that cannot be told (not singular, or the
        diagnosis is missing)."""
        if self.status != "singular" or self.singular_test is None or self.effective_frames is None \
                or self.block_size is None:
            return None
        return self.singular_test == "rank" and self.effective_frames < self.block_size

    @property
    def code(self) -> int:
        """:data:`OUTCOME_CODES` value of the status."""
        return OUTCOME_CODES[self.status]

    @property
    def failed(self) -> bool:
        """True when the fit produced no usable model."""
        return self.status not in CONVERGED_STATUSES

    def as_metrics(self) -> dict[str, float]:
        """Numbers for a metrics logger: code, failed flag, and the detail numbers (NaN if absent).

        ``singular_by_rank`` / ``singular_by_condition`` are 1 or 0 for a singular fit whose
        failed test is known (``"indefinite"`` counts as neither) and NaN otherwise;
        ``singular_for_lack_of_data`` likewise (:attr:`for_lack_of_data`).
        """
        nan = float("nan")

        def number(v):
            return nan if v is None else float(v)

        known = self.status == "singular" and self.singular_test is not None
        lack = self.for_lack_of_data
        return {
            "outcome_code": float(self.code),
            "fit_failed": float(self.failed),
            "min_eigenvalue": number(self.min_eigenvalue),
            "condition_number": number(self.condition_number),
            "failure_iteration": number(self.iteration),
            "n_empty_reseeds": float(self.n_empty_reseeds),
            "rank_deficiency": number(self.rank_deficiency),
            "correlation_condition_number": number(self.correlation_condition_number),
            "singular_by_rank": float(self.singular_test == "rank") if known else nan,
            "singular_by_condition": float(self.singular_test == "condition") if known else nan,
            "singular_for_lack_of_data": nan if lack is None else float(lack),
            "failure_block_size": number(self.block_size),
            "failure_effective_frames": number(self.effective_frames),
        }

    def as_dict(self) -> dict:
        return asdict(self)


def check_history(history, rtol: float = 1e-8, atol: float = 1e-6) -> FitOutcome | None:
    """The first failure a log-likelihood history shows, or None.

    Parameters
    ----------
    history : sequence of float
        Log-likelihood after each EM iteration (index = iteration).
    rtol, atol : float
        A step falls beyond round-off when ``previous - current > atol + rtol |previous|``
        (nats).

    Returns
    -------
    FitOutcome or None
        ``"nan"`` at the first NaN/inf entry, or ``"non-monotone"`` at the first fall
        beyond tolerance, whichever comes first; None for a sound history.
    """
    h = np.asarray(history, dtype=float).ravel()
    bad = np.flatnonzero(~np.isfinite(h))
    first_bad = int(bad[0]) if bad.size else len(h)
    # Only steps between finite values, before the first non-finite one, can "fall".
    prev, cur = h[:first_bad][:-1], h[:first_bad][1:]
    falls = np.flatnonzero(prev - cur > atol + rtol * np.abs(prev))
    if falls.size:
        k = int(falls[0]) + 1
        return FitOutcome(
            "non-monotone",
            f"log-likelihood fell from {h[k - 1]:.10g} to {h[k]:.10g} at iteration {k} "
            f"(drop {h[k - 1] - h[k]:.3g} > tolerance {atol + rtol * abs(h[k - 1]):.3g})",
            iteration=k,
        )
    if bad.size:
        return FitOutcome("nan", f"log-likelihood is {h[first_bad]} at iteration {first_bad}", iteration=first_bad)
    return None


def em_objective(records) -> list[float]:
    """The quantity EM climbs, per history record: ``log_likelihood``, plus ``log_prior`` when the
    model has a prior on its parameters (MAP-EM climbs the log posterior; its log-likelihood alone
    may fall, and is no failure).

    Parameters
    ----------
    records : sequence of mapping
        ``model.history_``: each with ``log_likelihood`` and, with a prior, ``log_prior``.

    Returns
    -------
    list of float
        What :func:`classify_fit` should check for monotonicity.
    """
    return [float(r["log_likelihood"]) + float(r.get("log_prior") or 0.0) for r in records]


def classify_fit(exception: BaseException | None = None, history=None, n_empty_reseeds: int = 0,
                 rtol: float = 1e-8, atol: float = 1e-6) -> FitOutcome:
    """The outcome of one fit, from the exception it raised and/or its log-likelihoods.

    Parameters
    ----------
    exception : FitFailure, optional
        What the fit raised.  Its class's ``reason`` attribute is the status
        (:class:`~sdtg.exceptions.SingularCovarianceError` -> ``"singular"`` with its
        ``min_eigenvalue``, ``condition_number`` and ``structure``;
        :class:`~sdtg.exceptions.NonFiniteLikelihoodError` -> ``"nan"`` and
        :class:`~sdtg.exceptions.LikelihoodDecreaseError` -> ``"non-monotone"``, with
        their ``iteration``); a reason with no status of its own gives ``"failed"``.
    history : sequence of float, optional
        Log-likelihood per iteration; checked by :func:`check_history` when no exception
        is given, so a fit that fell or went NaN without raising is still caught.
    n_empty_reseeds : int
        Components the fit had to re-seed.  When otherwise "ok" the status is
        ``"empty-component"`` (informational: the fit converged).
    rtol, atol : float
        Tolerance of the history check.

    Returns
    -------
    FitOutcome

    Raises
    ------
    TypeError
        If ``exception`` is not a :class:`~sdtg.exceptions.FitFailure`: any other error is
        a bug to surface, not a fit outcome to record.
    """
    if int(n_empty_reseeds) != n_empty_reseeds or n_empty_reseeds < 0:
        raise ValueError(f"n_empty_reseeds must be a non-negative integer; got {n_empty_reseeds!r}")
    n_empty_reseeds = int(n_empty_reseeds)
    if exception is not None:
        if not isinstance(exception, FitFailure):
            raise TypeError(
                f"exception must be a sdtg.exceptions.FitFailure to classify; got "
                f"{type(exception).__name__}: {exception}"
            )
        reason = getattr(exception, "reason", "failed")
        status = reason if reason in OUTCOME_CODES and reason not in CONVERGED_STATUSES else "failed"
        out = FitOutcome(status, str(exception), n_empty_reseeds=n_empty_reseeds)
        for name in ("min_eigenvalue", "condition_number", "iteration", "structure", "rank_deficiency",
                     "correlation_condition_number"):
            value = getattr(exception, name, None)
            if value is not None:
                setattr(out, name, value)
        if status == "singular":
            out.singular_test = getattr(exception, "test", None)
            block = getattr(exception, "block", None)
            out.block_size = None if block is None else len(block)
            frames = getattr(exception, "n_samples", None)
            out.effective_frames = None if frames is None else float(frames)
        return out
    if history is not None:
        bad = check_history(history, rtol=rtol, atol=atol)
        if bad is not None:
            bad.n_empty_reseeds = n_empty_reseeds
            return bad
    if n_empty_reseeds:
        return FitOutcome("empty-component",
                          f"{n_empty_reseeds} empty mixture component(s) re-seeded; the fit converged",
                          n_empty_reseeds=n_empty_reseeds)
    return FitOutcome("ok", "", n_empty_reseeds=0)

