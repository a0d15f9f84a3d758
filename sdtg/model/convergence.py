"""EM bookkeeping: the history of a fit, its stopping rule and its monotonicity check.

Like hmmlearn's ``ConvergenceMonitor``: the fit reports the log-likelihood after every
iteration (iteration 0 is the initialisation) and asks whether to stop.  On top of
hmmlearn, EM's guarantee is enforced (a fall beyond round-off raises
:class:`~sdtg.exceptions.LikelihoodDecreaseError`, a NaN/inf log-likelihood
:class:`~sdtg.exceptions.NonFiniteLikelihoodError`) and the per-iteration counters of the
fit (ridge uses, re-seeds, covariance keeps, floor uses) are kept with each record.
"""
from __future__ import annotations

import sys

import numpy as np

from sdtg.exceptions import LikelihoodDecreaseError, NonFiniteLikelihoodError

#: The per-iteration counters every history record carries (0 when not reported).
COUNTERS = ("ridge_uses", "empty_reseeds", "covariance_keeps", "floor_uses")


class ConvergenceMonitor:
    """History, stopping rule and monotonicity check of one EM fit.

    Parameters
    ----------
    tol : float
        Stop when an iteration gains less than ``tol`` nats of total log-likelihood
        (absolute, as in hmmlearn); a negative value never stops early.
    monotone_tolerance : float
        A drop larger than ``monotone_tolerance * (|LL| + n_frames)`` nats (LL: the previous
        log-likelihood) raises :class:`~sdtg.exceptions.LikelihoodDecreaseError`.
    n_frames : int
        Training frames (scales the round-off allowance).
    verbose : bool, default False
        Print one line per record to stderr.
    callback : callable, optional
        ``callback(owner, record)`` after every record, before any check.
    owner : object, optional
        The model passed to ``callback``.
    label : str, default "EM"
        Prefix of the verbose lines (e.g. ``"StyleHMM[dtg]"``).

    Attributes
    ----------
    history : list of dict
        One record per report: ``iter``, ``log_likelihood``, ``seconds``, ``delta`` (gain over
        the previous record; NaN for the first) and the :data:`COUNTERS`.  A fit with a prior
        on its parameters also records ``log_prior``; EM then maximises the log posterior
        ``log_likelihood + log_prior``, and ``delta``, the stopping rule and the
        monotonicity check are about that sum.
    converged : bool
        Whether the last report met the stopping rule.
    """

    def __init__(self, tol, monotone_tolerance, n_frames, verbose=False, callback=None, owner=None,
                 label="EM"):
        self.tol = tol
        self.monotone_tolerance = monotone_tolerance
        self.n_frames = n_frames
        self.verbose = verbose
        self.callback = callback
        self.owner = owner
        self.label = label
        self.history: list[dict] = []
        self.converged = False

    @property
    def iter(self) -> int:
        """EM iterations reported so far, not counting the initialisation."""
        return max(len(self.history) - 1, 0)

    def report(self, log_likelihood: float, seconds: float, counts: dict | None = None,
               exempt: bool = False, log_prior: float | None = None) -> dict:
        """Record one iteration (the first report is the initialisation) and check it.

        Parameters
        ----------
        log_likelihood : float
            Total log-likelihood of the parameters after the iteration.
        seconds : float
            Wall time of the iteration.
        counts : dict, optional
            The iteration's :data:`COUNTERS` (missing ones are 0).
        exempt : bool, default False
            The iteration is not an EM step (a component was re-seeded by hand): it is
            neither checked for monotonicity nor allowed to stop the fit.
        log_prior : float, optional
            log p(parameters) up to a constant, for a fit with a prior (MAP-EM): recorded, and
            the objective checked and compared with ``tol`` becomes log-likelihood + log prior.

        Returns
        -------
        dict
            The record appended to :attr:`history`.

        Raises
        ------
        NonFiniteLikelihoodError
            If ``log_likelihood`` is NaN or infinite (after the record and callback).
        LikelihoodDecreaseError
            If it fell below the previous record by more than the round-off allowance.
        """
        counts = counts or {}
        it = len(self.history)
        ll = float(log_likelihood)
        objective = ll if log_prior is None else ll + float(log_prior)
        previous = _objective(self.history[-1]) if self.history else None
        delta = np.nan if previous is None else objective - previous
        rec = {"iter": int(it), "log_likelihood": ll, "seconds": float(seconds), "delta": float(delta)}
        if log_prior is not None:
            rec["log_prior"] = float(log_prior)
        rec.update({key: int(counts.get(key, 0)) for key in COUNTERS})
        self.history.append(rec)
        if self.verbose:
            extra = "".join(f"  {k} {rec[k]}" for k in COUNTERS if rec[k])
            print(f"{self.label} iter {it:4d}  log-likelihood {ll:.8g}  "
                  f"delta {delta:+.4g}  {seconds:.3f}s{extra}", file=sys.stderr)
        if self.callback is not None:
            self.callback(self.owner, rec)
        if not np.isfinite(objective):
            raise NonFiniteLikelihoodError(it, ll if not np.isfinite(ll) else objective)
        self.converged = False
        if previous is None or exempt:
            return rec
        allowed = self.monotone_tolerance * (abs(previous) + self.n_frames)
        if delta < -allowed:
            raise LikelihoodDecreaseError(it, previous, objective, allowed)
        self.converged = delta < self.tol
        return rec


def _objective(record: dict) -> float:
    """What EM maximises, from a history record: the log-likelihood (plus the log prior, if any)."""
    return record["log_likelihood"] + record.get("log_prior", 0.0)
