"""What every styled HMM shares, whatever its states emit: EM's loop, the E-step, pi and A, inference.

After the shape of hmmlearn's ``BaseHMM``: this class runs Baum-Welch and answers queries
about hidden states, and an emission family (:class:`sdtg.model.hmm.StyleHMM`: mixtures of
stylized structured Gaussians) fills in the hooks

- ``_init(X, omega, lengths, bounds, rng, fresh)``: initial parameters, of the letters in
  ``fresh`` only (the others were given by the caller: a warm start);
- ``_compute_log_likelihood(X, omega)``: log b_j(x_t | theta) (T, N), plus whatever per-frame
  terms its statistics reuse (so no density is evaluated twice per iteration);
- ``_accumulate_sufficient_statistics(stats, X, omega, gamma, log_b, terms)``: add its
  statistics to the E-step's ``stats`` (which already hold the HMM's ``first`` and ``trans``);
- ``_do_mstep(stats, X, omega, iteration)``: update the parameters in ``params``, starting
  from :meth:`_hmm_mstep`'s pi and A, and commit them together;
- ``_check_fit(X, styles)``: every check before any state changes; returns the letters to
  initialise and the checked values of the given (warm-start) parameters;
- ``_begin_fit(X)``, ``_finish_fit(stats, styles, lengths)``: the fit's own state, and what is
  measured once EM has stopped (``stats`` is None after a failure);
- ``_log_prior()`` (optional): log p(parameters) of a family with a prior, so EM's history and
  checks follow the log posterior it maximises.

Parameters are named by letters, as in hmmlearn: ``s`` startprob, ``t`` transmat, and the
emission family's own (StyleHMM: ``w`` weights, ``m`` means, ``c`` covariances).  ``params``
says which EM updates (the others stay exactly as they are: frozen), ``init_params`` which
the fit initialises (the others are taken from the attributes already set: a warm start;
an attribute that is absent is initialised whatever ``init_params`` says, as in hmmlearn).

Every sequence carries its own style theta (Omega = [theta; 1] repeated over its frames), so
each inference method takes one style per sequence (:mod:`sdtg.model.sequences`).
"""
from __future__ import annotations

import time

import numpy as np

from sdtg.exceptions import FitFailure, NonFiniteLikelihoodError
from sdtg.model import emissions as em
from sdtg.model.convergence import ConvergenceMonitor
from sdtg.model.forward_backward import forward, forward_backward, forward_backward_batch, viterbi
from sdtg.model.sequences import as_sequence_list, styles_per_sequence, training_sequences

#: Largest magnitude of a feature or style value the model accepts: its square must stay finite
#: in a quadratic form summed over D dimensions.
MAX_MAGNITUDE = 1e150


class BaseStyleHMM:
    """EM (Baum-Welch) and inference for an HMM whose emissions depend on a per-sequence style.

    Not used on its own: a subclass supplies the emission family (module docstring) and the
    constructor; this class reads ``n_states``, ``n_iter``, ``tol``, ``random_state``,
    ``monotone_tolerance``, ``verbose``, ``callback``, ``params`` and ``init_params``.
    """

    #: Parameter letter -> fitted attribute, for ``params`` / ``init_params`` (a subclass
    #: extends it with its emission parameters).
    PARAMETER_LETTERS = {"s": "startprob_", "t": "transmat_"}

    # ------------------------------------------------------------------ params / init_params
    def _check_parameter_letters(self):
        """``params`` and ``init_params`` are strings of letters of :attr:`PARAMETER_LETTERS`."""
        known = "".join(self.PARAMETER_LETTERS)
        for name in ("params", "init_params"):
            value = getattr(self, name)
            if not isinstance(value, str):
                raise ValueError(f"{name} must be a string of parameter letters from {known!r} "
                                 f"({self._letter_legend()}); got {type(value).__name__} {value!r}")
            unknown = sorted(set(value) - set(known))
            if unknown:
                raise ValueError(f"{name}={value!r} has unknown letter(s) {unknown}; expected letters "
                                 f"from {known!r} ({self._letter_legend()})")

    def _letter_legend(self) -> str:
        return ", ".join(f"{k} {v.rstrip('_')}" for k, v in self.PARAMETER_LETTERS.items())

    def _letters_to_initialise(self) -> str:
        """The letters of ``init_params``, and those of every parameter not set (in letter order)."""
        return "".join(k for k, attr in self.PARAMETER_LETTERS.items()
                       if k in self.init_params or not hasattr(self, attr))

    # ------------------------------------------------------------------ fit
    def fit(self, sequences, styles, lengths=None):
        """Estimate the model by EM from styled training sequences.

        Parameters
        ----------
        sequences : list of ndarray (T_k, D), or one (T, D) array with ``lengths``
            Training sequences, T_k >= 2, all of width D.
        styles : array (K,) or (K, P)
            Style theta_k of each sequence ((K,) means P = 1).
        lengths : array-like of int (K,), optional
            Cut one concatenated ``sequences`` array into K sequences (hmmlearn's convention).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            On bad hyper-parameters, data or warm-start parameters, before any work.
        SingularCovarianceError
            A covariance block is not positive definite (with state, component, iteration).
        NonFiniteLikelihoodError, LikelihoodDecreaseError
            The log-likelihood became NaN/inf or fell beyond ``monotone_tolerance``.
        """
        self._validate_hyperparameters()
        seqs, styles = training_sequences(sequences, styles, lengths)
        lengths = np.array([len(X) for X in seqs])
        X = np.concatenate(seqs)
        fresh, given = self._check_fit(X, styles)
        omega = np.repeat(em.style_design(styles), lengths, axis=0)
        bounds = np.concatenate([[0], np.cumsum(lengths)])

        self.n_features_in_ = X.shape[1]
        self.n_style_ = styles.shape[1]
        self._style_scale = np.ptp(styles, axis=0)
        self.style_min_, self.style_max_ = styles.min(axis=0), styles.max(axis=0)
        monitor = ConvergenceMonitor(self.tol, self.monotone_tolerance, len(X), verbose=self.verbose,
                                     callback=self.callback, owner=self, label=self._monitor_label())
        self.history_, self.converged_, self.n_iter_ = monitor.history, False, 0
        self.failure_ = None
        for letter in fresh:
            self.__dict__.pop(self.PARAMETER_LETTERS[letter], None)
        self.__dict__.update(given)
        self._begin_fit(X)

        stats = None
        try:
            rng = np.random.default_rng(self.random_state)
            t0 = time.perf_counter()
            counts = self._init(X, omega, lengths, bounds, rng, fresh)
            ll, stats = self._do_estep(X, omega, bounds)
            monitor.report(ll, time.perf_counter() - t0, counts, log_prior=self._log_prior())
            for it in range(1, int(self.n_iter) + 1):
                t0 = time.perf_counter()
                counts = self._do_mstep(stats, X, omega, iteration=it)
                ll, stats = self._do_estep(X, omega, bounds)
                self.n_iter_ = it
                # A hand-made adjustment of the statistics (a re-seed) is not an EM step: the
                # one iteration it affects is exempt from the monotonicity check and cannot stop.
                monitor.report(ll, time.perf_counter() - t0, counts,
                               exempt=counts.get("empty_reseeds", 0) > 0, log_prior=self._log_prior())
                if monitor.converged:
                    self.converged_ = True
                    break
        except FitFailure as exc:
            self.failure_ = exc
            self._finish_fit(None, styles, lengths)
            raise
        self._finish_fit(stats, styles, lengths)
        return self

    def _do_estep(self, X, omega, bounds):
        """Total log-likelihood of the current parameters and the next M-step's statistics.

        Returns ``(log_likelihood, None)`` when some frame or sequence is impossible or a
        density is NaN/+inf (the monitor then stops the fit with the value).
        """
        log_b, terms = self._compute_log_likelihood(X, omega)
        if np.isnan(log_b).any() or (log_b == np.inf).any():
            return float(np.nan if np.isnan(log_b).any() else np.inf), None
        log_pi, log_A = self._log_params()
        # One compiled call over all sequences (the per-sequence Python loop cost ~0.2 s per iteration).
        lls, gamma, first, trans = forward_backward_batch(log_pi, log_A, log_b, bounds)
        bad = ~np.isfinite(lls)
        if bad.any():
            return float(lls[np.argmax(bad)]), None   # the first impossible sequence
        stats = {"first": first, "trans": trans}
        self._accumulate_sufficient_statistics(stats, X, omega, gamma, log_b, terms)
        return float(lls.sum()), stats

    def _hmm_mstep(self, stats, letters: str):
        """pi and A from the expected first states and transitions (paper Figure 4).

        Only the letters ``s`` / ``t`` in ``letters`` are updated; the others are returned as
        they are.  A state never left (zero expected outgoing transitions) keeps its previous
        row (uniform before the first).
        """
        first, trans = stats["first"], stats["trans"]
        N = len(first)
        startprob = first / first.sum() if "s" in letters else self.startprob_
        if "t" in letters:
            rows = trans.sum(axis=1, keepdims=True)
            prev = getattr(self, "transmat_", np.full((N, N), 1.0 / N))
            with np.errstate(invalid="ignore", divide="ignore"):
                transmat = np.where(rows > 0, trans / rows, prev)
        else:
            transmat = self.transmat_
        return startprob, transmat

    def _monitor_label(self) -> str:
        return type(self).__name__

    def _log_prior(self) -> float | None:
        """log p(parameters) up to a constant when the emission family has a prior (EM then
        maximises the log posterior); None (the default) for maximum likelihood."""
        return None

    # ------------------------------------------------------------------ input checks
    def _check_fitted(self):
        if not hasattr(self, "covariances_"):
            raise ValueError(f"this {type(self).__name__} is not fitted: call fit(...) or "
                             f"{type(self).__name__}.from_params(...)")

    def _check_sequence(self, X, name="X") -> np.ndarray:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[0] < 1:
            raise ValueError(f"{name} must be a (T, D) array with T >= 1; got shape {X.shape}")
        if X.shape[1] != self.n_features_in_:
            raise ValueError(f"{name} has {X.shape[1]} columns; the model has "
                             f"{self.n_features_in_} features")
        if not np.isfinite(X).all():
            raise ValueError(f"{name} contains NaN or inf")
        big = float(np.abs(X).max())
        if big > MAX_MAGNITUDE:
            raise ValueError(f"{name} has a value of magnitude {big:.3g}, beyond {MAX_MAGNITUDE:g}: its "
                             f"square overflows float64 in the Gaussian densities")
        return X

    def _omega(self, style, name="style") -> np.ndarray:
        """Omega = [theta; 1] (P+1,) from a scalar, (P,) or (1, P) style."""
        P = self.n_style_
        if style is None:
            if P == 0:
                return np.ones(1)
            raise ValueError(f"{name} is required: the model has {P} style dimension(s)")
        theta = np.asarray(style, dtype=float).reshape(-1)
        if theta.shape != (P,):
            raise ValueError(f"{name} must have {P} value(s) (the model's style dimension); got "
                             f"shape {np.shape(style)}")
        if not np.isfinite(theta).all():
            raise ValueError(f"{name} contains NaN or inf")
        if np.abs(theta).max(initial=0.0) > MAX_MAGNITUDE:
            raise ValueError(f"{name} {theta.tolist()} has a value beyond {MAX_MAGNITUDE:g}: the "
                             f"means Z [theta; 1] overflow")
        return np.append(theta, 1.0)

    def _inference_inputs(self, X, style, lengths):
        """[(X_k, Omega_k)] checked against the model, and whether ``X`` was one plain array."""
        self._check_fitted()
        seqs, single = as_sequence_list(X, lengths)
        if single:
            return [(self._check_sequence(seqs[0]), self._omega(style))], True
        styles = styles_per_sequence(style, len(seqs), self.n_style_)
        return [(self._check_sequence(x, f"X[{k}]"), self._omega(s, f"style[{k}]"))
                for k, (x, s) in enumerate(zip(seqs, styles))], False

    # ------------------------------------------------------------------ inference
    def _frame_log_likelihood(self, X, omega) -> np.ndarray:
        """log b_j(x_t | theta) (T, N) of one sequence of style Omega (P+1,)."""
        om = np.broadcast_to(omega, (len(X), len(omega)))
        return self._compute_log_likelihood(X, om)[0]

    def _log_params(self):
        with np.errstate(divide="ignore"):
            return np.log(self.startprob_), np.log(self.transmat_)

    def score(self, X, style=None, lengths=None) -> float:
        """Total log-likelihood log P(X | theta), summed over the sequences.

        Parameters
        ----------
        X : ndarray (T, D); a list of them; or one (T, D) array with ``lengths``
        style : scalar or array (P,) for one sequence; (K, P) or (K,) (P = 1) for K sequences
            None for a style-free model (P = 0).
        lengths : array-like of int (K,), optional
            Cut one concatenated ``X`` into K sequences (hmmlearn's convention).

        Returns
        -------
        float
            The sum, in order, of each sequence's log-likelihood.
        """
        parts, _ = self._inference_inputs(X, style, lengths)
        log_pi, log_A = self._log_params()
        total = 0.0
        for x, omega in parts:
            total += forward(log_pi, log_A, self._frame_log_likelihood(x, omega))[1]
        return float(total)

    def score_samples(self, X, style=None, lengths=None):
        """Log-likelihood and state posteriors gamma_t(j) (arguments as :meth:`score`).

        Returns
        -------
        logprob : float
            Summed over the sequences, in order.
        posteriors : ndarray (T, N)
            Rows sum to 1; sequences concatenated.

        Raises
        ------
        NonFiniteLikelihoodError
            If a sequence has zero likelihood (its posteriors are undefined).
        """
        parts, single = self._inference_inputs(X, style, lengths)
        log_pi, log_A = self._log_params()
        total, posteriors = 0.0, []
        for x, omega in parts:
            ll, gamma, _ = forward_backward(log_pi, log_A, self._frame_log_likelihood(x, omega))
            if not np.isfinite(ll):
                raise NonFiniteLikelihoodError(0, ll)
            total += ll
            posteriors.append(gamma)
        return float(total), posteriors[0] if single else np.concatenate(posteriors)

    def predict_proba(self, X, style=None, lengths=None) -> np.ndarray:
        """State posteriors gamma_t(j), (T, N), sequences concatenated (arguments as :meth:`score`)."""
        return self.score_samples(X, style, lengths)[1]

    def decode(self, X, style=None, lengths=None):
        """Viterbi: (log P(path, X) summed over the sequences, paths concatenated (T,) of int)."""
        parts, single = self._inference_inputs(X, style, lengths)
        log_pi, log_A = self._log_params()
        total, paths = 0.0, []
        for x, omega in parts:
            path, lp = viterbi(log_pi, log_A, self._frame_log_likelihood(x, omega))
            total += lp
            paths.append(path)
        return float(total), paths[0] if single else np.concatenate(paths)

    def predict(self, X, style=None, lengths=None) -> np.ndarray:
        """Most likely state path (Viterbi), (T,) of int, sequences concatenated."""
        return self.decode(X, style, lengths)[1]
