"""StyleHMM: the HMM/Mix-SDTG of Wang, Liu & Zhou, fitted by EM (paper II.B-C, DESIGN section 1).

N hidden states; state j emits a mixture of M stylized structured Gaussians

    b_j(x | theta) = sum_m w_jm N(x; Z_jm Omega, Sigma_jm),   Omega = [theta; 1],

where every training sequence k carries its own known style theta_k (P dims).  Sigma_jm is
a junction-tree Gaussian from :mod:`sdtg.structure` (full, diag, tree, dtg, pca) learned on
the style residuals x - Z_jm Omega.

EM (Baum-Welch), one iteration = M-step then E-step:

- E-step: exact log-space forward-backward over all sequences at once (:mod:`sdtg.model.forward_backward`),
  giving gamma_kt(j), the time-summed xi_k(i, j) and the component responsibilities
  gamma_kt(j, m) (paper eq. 8).
- M-step (paper Figure 4): pi_j ∝ sum_k gamma_k1(j); a_ij ∝ sum xi(i, j);
  w_jm ∝ sum gamma(j, m); Z_jm by weighted least squares; S_jm the weighted residual
  scatter; Sigma_jm = the structure learner's fit of S_jm, kept only if it does not
  lower the EM objective (a generalised-EM safeguard, see :class:`StyleHMM` Notes).

The initial labels are :mod:`sdtg.model.init`'s, the history, stopping rule and
monotonicity check :class:`sdtg.model.convergence.ConvergenceMonitor`'s, and the files
:mod:`sdtg.model.io`'s.

Failures are results (:mod:`sdtg.exceptions`): a singular covariance block, a NaN/inf
log-likelihood or a log-likelihood that falls beyond round-off stops the fit with an
exception, after the history so far and the exception (``failure_``) are stored on the model.
"""
from __future__ import annotations

import numbers
import time

import numpy as np

from sdtg.exceptions import FitFailure, NonFiniteLikelihoodError, SingularCovarianceError
from sdtg.model import emissions as em
from sdtg.model.convergence import ConvergenceMonitor
from sdtg.model.forward_backward import forward, forward_backward, forward_backward_batch, viterbi
from sdtg.model.init import INIT_METHODS, initial_labels
from sdtg.model.io import load_model, save_model
from sdtg.structure import STRUCTURES, StructuredGaussian, make_covariance

#: A component whose total responsibility (effective frame count) falls below this is
#: empty and is re-seeded before the M-step (counted in ``n_empty_reseeds_``).
EMPTY_COMPONENT_WEIGHT = 1e-3

#: A component that takes more than this share of its responsibility from one training style
#: value has an unidentified style slope W_jm (counted in ``unidentified_components_``).
UNIDENTIFIED_SHARE = 0.95

#: Largest magnitude of a feature or style value the model accepts: its square must stay finite
#: in a quadratic form summed over D dimensions.
MAX_MAGNITUDE = 1e150

COVARIANCE_TYINGS = ("none", "state")


class StyleHMM:
    """HMM whose states emit mixtures of stylized structured Gaussians (HMM/Mix-SDTG).

    Parameters
    ----------
    n_states : int, default 4
        Number of hidden states N.
    n_mix : int, default 2
        Mixture components M per state.
    structure : str, default "dtg"
        Covariance structure, a key of :data:`sdtg.structure.STRUCTURES`
        (``"full"``, ``"diag"``, ``"tree"``, ``"dtg"``, ``"pca"``).
    n_iter : int, default 50
        Maximum number of EM iterations (0: initialisation only).
    tol : float, default 1e-4
        Convergence threshold: stop when an iteration gains less than ``tol`` nats of total
        log-likelihood (absolute, as in hmmlearn).  A negative value (e.g. ``-inf``) never
        stops early: exactly ``n_iter`` iterations run.
    random_state : int, numpy Generator or None
        Seed of the initialisation (k-means seeding).
    init : {"kmeans", "uniform", "phase"}, default "kmeans"
        ``"kmeans"``: states by k-means over all (standardised) frames, components by
        k-means within each state.  ``"uniform"``: each sequence cut into ``n_states``
        equal consecutive segments (a left-to-right walk), components by k-means within.
        ``"phase"``: states by the phase angle of each frame on the first two principal
        axes of the pooled style residuals (a gait cycle is a loop there), cut into
        ``n_states`` equal arcs (where they start is the seed's choice), so every state starts
        with the same phase of every take; components are the sub-arcs of each state's arc.
        Start and transition probabilities start from the label counts plus one
        (so no transition starts at an exact zero, which EM could never leave).
    structure_options : dict, optional
        Keyword arguments of :func:`sdtg.structure.make_covariance` (``variance_floor``,
        ``regularization``, ``max_condition``, ``n_components`` for ``"pca"``).
    groups : list of array of int, optional
        Vertex groups of the structure graph (``block="joint"``); None: one vertex per dim.
    covariance_tying : {"none", "state"}, default "none"
        ``"none"``: every component has its own Sigma_jm (the paper).  ``"state"``: the M
        components of a state share one structured covariance, fitted to their pooled
        residual scatter (exact M-step of the tied model).  With takes of different
        variability, untied components prefer to specialise on one take each -- their
        style slope is then unidentified (``unidentified_components_``); tying removes
        what they gain from it.
    ridge : float, default 1e-6
        Relative ridge on the style slopes of a component whose style Gram matrix is
        degenerate (fewer than P+1 affinely independent styles seen with weight).  Used
        only then, and every use is counted in ``ridge_uses_``.
    monotone_tolerance : float, default 1e-8
        EM never lowers the log-likelihood; a drop larger than
        ``monotone_tolerance * (|LL| + n_frames)`` nats raises
        :class:`~sdtg.exceptions.LikelihoodDecreaseError`.  The default admits round-off
        (about 1e-13 relative per frame in practice) with a wide margin and nothing else.
    verbose : bool, default False
        Print one line per EM iteration to stderr.
    callback : callable, optional
        ``callback(model, record)`` after every history record (including iteration 0,
        the initialisation), e.g. for progress bars or metric logging.

    Attributes
    ----------
    startprob_ : ndarray (N,)
    transmat_ : ndarray (N, N)
        ``transmat_[i, j] = P(q_{t+1} = j | q_t = i)``; exact zeros are kept.
    weights_ : ndarray (N, M)
    means_ : ndarray (N, M, D, P+1)
        Z_jm = [W_jm, mu_jm]: the component mean at style theta is ``Z_jm @ [theta, 1]``.
    covariances_ : list of list of StructuredGaussian
        Sigma_jm, ``covariances_[j][m]``.
    n_features_in_ : int
        D.
    n_style_ : int
        P.
    history_ : list of dict
        One record per EM iteration (iteration 0 is the initialisation):
        ``iter``, ``log_likelihood`` (total over the training sequences, of the parameters
        after that iteration), ``seconds`` (wall time of the iteration), ``delta`` (gain
        over the previous record; NaN for iteration 0), and the counts ``ridge_uses``,
        ``empty_reseeds``, ``floor_uses`` of that iteration.
    converged_ : bool
    n_iter_ : int
        EM iterations performed (not counting the initialisation).
    ridge_uses_ : int
        Components regularised by the style ridge, summed over all M-steps.
    n_empty_reseeds_ : int
        Empty components re-seeded, summed over the fit.
    n_covariance_keeps_ : int
        Component M-steps in which the new structured fit explained the new residual
        scatter worse than the previous covariance or graph, which was used instead
        (see Notes).
    floor_uses_ : int
        Variance-floor uses of the structure learner over the fit.
    failure_ : FitFailure or None
        The exception that stopped the last fit, if any.
    style_values_ : ndarray (S, P)
        The distinct training style vectors.
    component_style_shares_ : ndarray (N, M, S)
        Share of each component's final responsibility that comes from frames of each
        training style value (rows sum to 1 for a used component).
    unidentified_components_ : int
        Components (with at least one frame of weight) that take more than
        :data:`UNIDENTIFIED_SHARE` of their responsibility from one style value: their style
        slope W_jm is not identified by the data (0 when training has a single style value).

    Notes
    -----
    Generalised EM.  Baum-Welch guarantees a non-decreasing likelihood only if every
    M-step maximises (or at least does not lower) the expected complete-data
    log-likelihood Q.  pi, A, w and Z_jm are exact maximisers; the structure learners are
    not always: the DTG search is greedy, tree and DTG graphs are chosen on the floored
    scatter, and floors/regularisation move a fit away from the maximum.  So the new
    Sigma_jm is compared on its Q term on the new residual scatter,
    -1/2 (log det Sigma + tr(Sigma^-1 S_jm)), with the previous Sigma_jm; if it loses, the
    better of the previous Sigma_jm and (tree, dtg) the previous graph refitted to S_jm is
    used instead, and counted (``n_covariance_keeps_``, ``history_[i]["covariance_keeps"]``).
    Because the weighted least-squares Z_jm is optimal for any Sigma, this makes every
    iteration a GEM step and the likelihood cannot fall beyond round-off.

    Initialisation clusters the *style residuals* x - B Omega (B: one least-squares fit of
    all frames on Omega) rather than the frames, so that components are not split by
    style (a component that sees one style only has an unidentified W_jm).
    """

    def __init__(self, n_states=4, n_mix=2, structure="dtg", n_iter=50, tol=1e-4, random_state=None,
                 init="kmeans", structure_options=None, groups=None, ridge=1e-6,
                 monotone_tolerance=1e-8, verbose=False, callback=None, covariance_tying="none"):
        self.n_states = n_states
        self.n_mix = n_mix
        self.structure = structure
        self.n_iter = n_iter
        self.tol = tol
        self.random_state = random_state
        self.init = init
        self.structure_options = structure_options
        self.groups = groups
        self.ridge = ridge
        self.monotone_tolerance = monotone_tolerance
        self.verbose = verbose
        self.callback = callback
        self.covariance_tying = covariance_tying

    # ------------------------------------------------------------------ params
    _PARAM_NAMES = ("n_states", "n_mix", "structure", "n_iter", "tol", "random_state", "init",
                    "structure_options", "groups", "ridge", "monotone_tolerance", "verbose",
                    "callback", "covariance_tying")

    def get_params(self, deep: bool = True) -> dict:
        """Constructor arguments (scikit-learn convention)."""
        return {name: getattr(self, name) for name in self._PARAM_NAMES}

    def set_params(self, **params) -> "StyleHMM":
        """Set constructor arguments (scikit-learn convention)."""
        for name, value in params.items():
            if name not in self._PARAM_NAMES:
                raise ValueError(f"unknown parameter {name!r} for StyleHMM; expected one of "
                                 f"{list(self._PARAM_NAMES)}")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        return (f"StyleHMM(n_states={self.n_states}, n_mix={self.n_mix}, "
                f"structure={self.structure!r}, n_iter={self.n_iter})")

    def _validate_hyperparameters(self):
        for name in ("n_states", "n_mix"):
            v = getattr(self, name)
            if isinstance(v, (bool, np.bool_)) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1; got {v!r}")
        if isinstance(self.n_iter, (bool, np.bool_)) or not isinstance(self.n_iter, numbers.Integral) \
                or self.n_iter < 0:
            raise ValueError(f"n_iter must be an integer >= 0; got {self.n_iter!r}")
        if self.structure not in STRUCTURES:
            raise ValueError(f"structure must be one of {sorted(STRUCTURES)}; got {self.structure!r}")
        if self.init not in INIT_METHODS:
            raise ValueError(f"init must be one of {list(INIT_METHODS)}; got {self.init!r}")
        if self.covariance_tying not in COVARIANCE_TYINGS:
            raise ValueError(f"covariance_tying must be one of {list(COVARIANCE_TYINGS)}; got "
                             f"{self.covariance_tying!r}")
        if not isinstance(self.tol, numbers.Real) or np.isnan(self.tol) or self.tol == np.inf:
            raise ValueError(f"tol must be a number < inf (negative: never stop early); got {self.tol!r}")
        v = self.monotone_tolerance
        if not isinstance(v, numbers.Real) or not np.isfinite(v) or v < 0:
            raise ValueError(f"monotone_tolerance must be a finite number >= 0; got {v!r}")
        if not isinstance(self.ridge, numbers.Real) or not np.isfinite(self.ridge) or self.ridge <= 0:
            raise ValueError(f"ridge must be a finite number > 0; got {self.ridge!r}")
        if self.structure_options is not None and not isinstance(self.structure_options, dict):
            raise ValueError(f"structure_options must be a dict or None; got "
                             f"{type(self.structure_options).__name__}")
        if "groups" in (self.structure_options or {}):
            raise ValueError("pass vertex groups as StyleHMM(groups=...), not in structure_options")
        if self.callback is not None and not callable(self.callback):
            raise ValueError(f"callback must be callable or None; got {type(self.callback).__name__}")

    def _make_learner(self):
        try:
            return make_covariance(self.structure, groups=self.groups, **(self.structure_options or {}))
        except TypeError as e:  # an option the learner does not take
            raise ValueError(f"structure_options {self.structure_options!r} not accepted by "
                             f"structure {self.structure!r}: {e}") from None

    # ------------------------------------------------------------------ input checks
    @staticmethod
    def _check_training_data(sequences, styles):
        if isinstance(sequences, np.ndarray):
            # one (T, D) sequence, or a stack (K, T, D) of equal-length ones
            sequences = [sequences] if sequences.ndim == 2 else list(sequences)
        if not isinstance(sequences, (list, tuple)) or len(sequences) == 0:
            raise ValueError("sequences must be a non-empty list of (T_k, D) arrays; got "
                             f"{type(sequences).__name__}")
        seqs = []
        for k, X in enumerate(sequences):
            X = np.asarray(X, dtype=float)
            if X.ndim != 2:
                raise ValueError(f"sequences[{k}] must be a 2-D (T, D) array; got shape {X.shape}")
            if X.shape[0] < 2:
                raise ValueError(f"sequences[{k}] has {X.shape[0]} frame(s); EM needs at least 2 "
                                 f"per sequence")
            if seqs and X.shape[1] != seqs[0].shape[1]:
                raise ValueError(f"sequences[{k}] has {X.shape[1]} columns; sequences[0] has "
                                 f"{seqs[0].shape[1]} (all sequences must have the same width D)")
            if X.shape[1] < 1:
                raise ValueError(f"sequences[{k}] has no feature columns")
            bad = ~np.isfinite(X)
            if bad.any():
                t, d = np.argwhere(bad)[0]
                raise ValueError(f"sequences[{k}] contains NaN or inf ({int(bad.sum())} entries; "
                                 f"first at frame {t}, dimension {d})")
            seqs.append(X)
        K = len(seqs)
        if styles is None:
            raise ValueError("styles must be given: one style value (or vector) per sequence")
        S = np.asarray(styles, dtype=float)
        if S.ndim == 0:
            S = S.reshape(1, 1)
        elif S.ndim == 1:
            S = S[:, None]  # one scalar style per sequence
        if S.ndim != 2 or S.shape[0] != K:
            raise ValueError(f"styles must have one row per sequence: expected shape ({K},) or "
                             f"({K}, P); got {np.shape(styles)}")
        if not np.isfinite(S).all():
            raise ValueError("styles contains NaN or inf")
        return seqs, S

    def _check_fitted(self):
        if not hasattr(self, "covariances_"):
            raise ValueError("this StyleHMM is not fitted: call fit(...) or StyleHMM.from_params(...)")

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

    # ------------------------------------------------------------------ fit
    def fit(self, sequences, styles) -> "StyleHMM":
        """Estimate the model by EM from styled training sequences.

        Parameters
        ----------
        sequences : list of ndarray (T_k, D)
            Training sequences, T_k >= 2, all of width D.
        styles : array (K,) or (K, P)
            Style theta_k of each sequence ((K,) means P = 1).

        Returns
        -------
        self

        Raises
        ------
        ValueError
            On bad hyper-parameters or data, before any work.
        SingularCovarianceError
            A covariance block is not positive definite (with state, component, iteration).
        NonFiniteLikelihoodError, LikelihoodDecreaseError
            The log-likelihood became NaN/inf or fell beyond ``monotone_tolerance``.
        """
        self._validate_hyperparameters()
        seqs, styles = self._check_training_data(sequences, styles)
        learner = self._make_learner()
        N, M = int(self.n_states), int(self.n_mix)
        lengths = np.array([len(X) for X in seqs])
        X = np.concatenate(seqs)
        if len(X) < N * M:
            raise ValueError(f"n_states * n_mix = {N * M} components exceed the {len(X)} training "
                             f"frames")
        omega = np.repeat(em.style_design(styles), lengths, axis=0)
        bounds = np.concatenate([[0], np.cumsum(lengths)])

        self.n_features_in_ = X.shape[1]
        self.n_style_ = styles.shape[1]
        self._style_scale = np.ptp(styles, axis=0)
        self.style_min_, self.style_max_ = styles.min(axis=0), styles.max(axis=0)
        monitor = ConvergenceMonitor(self.tol, self.monotone_tolerance, len(X), verbose=self.verbose,
                                     callback=self.callback, owner=self,
                                     label=f"StyleHMM[{self.structure}]")
        self.history_, self.converged_, self.n_iter_ = monitor.history, False, 0
        self.ridge_uses_, self.n_empty_reseeds_, self.floor_uses_ = 0, 0, 0
        self.n_covariance_keeps_ = 0
        self.failure_ = None
        self.learner_ = learner
        for name in ("startprob_", "transmat_", "weights_", "means_", "covariances_"):
            self.__dict__.pop(name, None)

        try:
            floors = learner.floor_uses_
            learner.prepare(X)
            rng = np.random.default_rng(self.random_state)
            t0 = time.perf_counter()
            resp, first, trans = self._initial_assignment(X, omega, lengths, bounds, rng)
            counts = self._m_step(resp, first, trans, X, omega, iteration=0)
            ll, stats = self._e_step(X, omega, bounds)
            counts["floor_uses"] = learner.floor_uses_ - floors
            monitor.report(ll, time.perf_counter() - t0, counts)
            for it in range(1, int(self.n_iter) + 1):
                t0, floors = time.perf_counter(), learner.floor_uses_
                resp, first, trans, log_comp = stats
                reseeds = self._reseed_empty(resp, log_comp)
                counts = self._m_step(resp, first, trans, X, omega, iteration=it)
                counts["empty_reseeds"] = reseeds
                ll, stats = self._e_step(X, omega, bounds)
                counts["floor_uses"] = learner.floor_uses_ - floors
                self.n_iter_ = it
                # A re-seed moves responsibility by hand, which is not an EM step: the one
                # iteration it affects is exempt from the monotonicity check and cannot stop.
                monitor.report(ll, time.perf_counter() - t0, counts, exempt=reseeds > 0)
                if monitor.converged:
                    self.converged_ = True
                    break
        except FitFailure as exc:
            self.failure_ = exc
            self.floor_uses_ = learner.floor_uses_
            raise
        self.floor_uses_ = learner.floor_uses_
        self._diagnose_style(stats[0], styles, lengths)
        return self

    def _diagnose_style(self, resp, styles, lengths):
        """Which training style values feed each component (see ``component_style_shares_``)."""
        values, which = np.unique(styles, axis=0, return_inverse=True)
        frame_style = np.repeat(np.asarray(which).ravel(), lengths)
        shares = np.stack([resp[frame_style == s].sum(axis=0) for s in range(len(values))], axis=-1)
        totals = shares.sum(axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            shares = np.where(totals > 0, shares / totals, 0.0)
        self.component_style_shares_ = shares
        self.style_values_ = values
        used = totals[..., 0] >= 1.0                      # at least one frame's worth of weight
        if len(values) < 2:
            self.unidentified_components_ = 0
        else:
            self.unidentified_components_ = int(np.sum(used & (shares.max(axis=-1) > UNIDENTIFIED_SHARE)))

    # ------------------------------------------------------------------ initialisation
    def _initial_assignment(self, X, omega, lengths, bounds, rng):
        """Hard responsibilities (T, N, M) and smoothed start/transition counts."""
        N, M = int(self.n_states), int(self.n_mix)
        states, comps = initial_labels(X, omega, lengths, N, M, self.init, rng)
        resp = np.zeros((len(X), N, M))
        resp[np.arange(len(X)), states, comps] = 1.0
        first = np.ones(N)
        trans = np.ones((N, N))
        for a, b in zip(bounds[:-1], bounds[1:]):
            s = states[a:b]
            first[s[0]] += 1
            np.add.at(trans, (s[:-1], s[1:]), 1.0)
        return resp, first, trans

    def _reseed_empty(self, resp, log_comp) -> int:
        """Give every empty component half of the heaviest component's worst-explained frames.

        The donor is the heaviest component of the same state when that state has weight,
        else the heaviest component overall; its frames are ranked by their own component
        log-density, and the worst-explained ones carrying half its responsibility move to
        the empty component (in place on ``resp``).
        """
        totals = resp.sum(axis=0)
        N, M = totals.shape
        n = 0
        for j, m in zip(*np.nonzero(totals < EMPTY_COMPONENT_WEIGHT)):
            if totals[j].sum() - totals[j, m] >= 2 * EMPTY_COMPONENT_WEIGHT:
                dj, dm = j, int(np.argmax(totals[j]))
            else:
                dj, dm = np.unravel_index(int(np.argmax(totals)), totals.shape)
            w = resp[:, dj, dm]
            order = np.argsort(log_comp[:, dj, dm])          # worst explained first
            order = order[w[order] > 0]
            cum = np.cumsum(w[order])
            # the worst-explained frames up to half of the donor's weight; the donor keeps one
            n_move = int(np.searchsorted(cum, 0.5 * cum[-1])) + 1
            move = order[:min(max(n_move, 1), max(len(order) - 1, 1))]
            resp[move, j, m] += w[move]
            resp[move, dj, dm] = 0.0
            totals = resp.sum(axis=0)
            n += 1
        self.n_empty_reseeds_ += n
        return n

    # ------------------------------------------------------------------ EM steps
    def _m_step(self, resp, first, trans, X, omega, iteration) -> dict:
        """Figure 4's updates from responsibilities and (expected) counts; commits atomically."""
        N, M = resp.shape[1:]
        startprob = first / first.sum()
        rows = trans.sum(axis=1, keepdims=True)
        # A state never left (zero expected outgoing transitions) keeps its previous row.
        prev = getattr(self, "transmat_", np.full((N, N), 1.0 / N))
        with np.errstate(invalid="ignore", divide="ignore"):
            transmat = np.where(rows > 0, trans / rows, prev)
        totals = resp.sum(axis=0)
        state_totals = totals.sum(axis=1, keepdims=True)
        prev_w = getattr(self, "weights_", np.full((N, M), 1.0 / M))
        with np.errstate(invalid="ignore", divide="ignore"):
            weights = np.where(state_totals > 0, totals / state_totals, prev_w)
        Z, degenerate = em.regress_means(resp, X, omega, float(self.ridge), self._style_scale)
        # The diagonal structure reads only the scatters' diagonals: squares, not D x D products.
        S, totals = em.residual_scatters(resp, X, omega, Z, diagonal=self.structure == "diag")
        previous = getattr(self, "covariances_", None)
        covs, keeps = [], 0
        for j in range(N):
            if self.covariance_tying == "state":
                # one covariance per state, on the components' pooled residual scatter
                share = totals[j] / max(float(totals[j].sum()), np.finfo(float).tiny)
                Sj = np.tensordot(share, S[j], axes=1)
                g = self._fit_component(Sj, totals[j].sum(), j, 0, iteration)
                if previous is not None:
                    g, kept = self._safeguard(previous[j][0], g, Sj)
                    keeps += kept
                covs.append([g] * M)
                continue
            row = []
            for m in range(M):
                g = self._fit_component(S[j, m], totals[j, m], j, m, iteration)
                if previous is not None:
                    g, kept = self._safeguard(previous[j][m], g, S[j, m])
                    keeps += kept
                row.append(g)
            covs.append(row)
        self.startprob_, self.transmat_, self.weights_ = startprob, transmat, weights
        self.means_, self.covariances_ = Z, covs
        n_ridge = int(degenerate.sum())
        self.ridge_uses_ += n_ridge
        self.n_covariance_keeps_ += keeps
        return {"ridge_uses": n_ridge, "covariance_keeps": keeps}

    def _fit_component(self, S, n_samples, j, m, iteration) -> StructuredGaussian:
        try:
            return self.learner_.fit(S, n_samples=float(n_samples))
        except SingularCovarianceError as e:
            where = f"state {j}, component {m}, EM iteration {iteration}, {n_samples:.4g} effective frames"
            err = SingularCovarianceError(e.structure, e.block, e.min_eigenvalue, e.condition_number,
                                          context=f"{e.context}; {where}" if e.context else where)
            err.state, err.component, err.iteration, err.n_samples = j, m, iteration, float(n_samples)
            raise err from e

    def _safeguard(self, old, new, S):
        """GEM safeguard: the candidate with the highest Q term on scatter ``S``.

        The new fit is kept unless the previous covariance explains ``S`` better; then the
        better of the previous covariance and (for the structures whose graph is learned
        from the data, tree and dtg) the previous graph refitted to ``S`` -- which lets EM
        keep improving inside a graph the greedy search did not find again -- is used.
        Returns (chosen, 1 if it is not the new fit else 0).
        """
        q_new = _expected_loglik(new, S)
        margin = 1e-12 * (abs(q_new) + len(S))     # round-off ties go to the new fit
        q_old = _expected_loglik(old, S)
        if q_old <= q_new + margin:
            return new, 0
        # The new fit lost: the previous graph refitted to S may do better than either.
        best, q_best = old, q_old
        if self.learner_.learns_graph and old.basis is None:
            try:
                refit = self.learner_.refit(S, old)
            except SingularCovarianceError:
                refit = None  # the old graph no longer fits: not a candidate
            if refit is not None and _expected_loglik(refit, S) > q_best:
                best = refit
        return best, 1

    def _e_step(self, X, omega, bounds):
        """Total log-likelihood and the statistics of the next M-step."""
        log_comp = em.component_log_likelihoods(X, omega, self.weights_, self.means_, self.covariances_)
        log_b = em.mixture_log_likelihoods(log_comp)
        if np.isnan(log_b).any() or (log_b == np.inf).any():
            return float(np.nan if np.isnan(log_b).any() else np.inf), None
        with np.errstate(divide="ignore"):
            log_pi, log_A = np.log(self.startprob_), np.log(self.transmat_)
        # One compiled call over all sequences (the per-sequence Python loop cost ~0.2 s per iteration).
        lls, gamma, first, trans = forward_backward_batch(log_pi, log_A, log_b, bounds)
        bad = ~np.isfinite(lls)
        if bad.any():
            return float(lls[np.argmax(bad)]), None   # the first impossible sequence, as before
        resp = em.component_responsibilities(gamma, log_comp, log_b)
        return float(lls.sum()), (resp, first, trans, log_comp)

    # ------------------------------------------------------------------ inference
    def _log_emission(self, X, omega) -> np.ndarray:
        om = np.broadcast_to(omega, (len(X), len(omega)))
        return em.mixture_log_likelihoods(
            em.component_log_likelihoods(X, om, self.weights_, self.means_, self.covariances_))

    def _log_params(self):
        with np.errstate(divide="ignore"):
            return np.log(self.startprob_), np.log(self.transmat_)

    def score(self, X, style=None) -> float:
        """Total log-likelihood log P(X | theta).

        Parameters
        ----------
        X : ndarray (T, D), or a list of them
        style : scalar or array (P,); for a list of sequences an array (K, P) or (K,)

        Returns
        -------
        float
        """
        self._check_fitted()
        if isinstance(X, (list, tuple)):
            if self.n_style_ == 0:
                styles = [None] * len(X)
            else:
                styles = np.asarray(style, dtype=float)
                if styles.size != len(X) * self.n_style_:
                    raise ValueError(f"style must have shape ({len(X)}, {self.n_style_}) for "
                                     f"{len(X)} sequences; got {np.shape(style)}")
                styles = styles.reshape(len(X), self.n_style_)
            return float(sum(self.score(x, s) for x, s in zip(X, styles)))
        X = self._check_sequence(X)
        log_pi, log_A = self._log_params()
        return forward(log_pi, log_A, self._log_emission(X, self._omega(style)))[1]

    def score_samples(self, X, style=None):
        """Log-likelihood and state posteriors gamma_t(j).

        Returns
        -------
        logprob : float
        posteriors : ndarray (T, N)
            Rows sum to 1.
        """
        self._check_fitted()
        X = self._check_sequence(X)
        log_pi, log_A = self._log_params()
        ll, gamma, _ = forward_backward(log_pi, log_A, self._log_emission(X, self._omega(style)))
        if not np.isfinite(ll):
            raise NonFiniteLikelihoodError(0, ll)
        return ll, gamma

    def predict_proba(self, X, style=None) -> np.ndarray:
        """State posteriors gamma_t(j), (T, N)."""
        return self.score_samples(X, style)[1]

    def predict(self, X, style=None) -> np.ndarray:
        """Most likely state path (Viterbi), (T,) of int."""
        self._check_fitted()
        X = self._check_sequence(X)
        log_pi, log_A = self._log_params()
        return viterbi(log_pi, log_A, self._log_emission(X, self._omega(style)))[0]

    def decode(self, X, style=None):
        """Viterbi: (log P(path, X), path)."""
        self._check_fitted()
        X = self._check_sequence(X)
        log_pi, log_A = self._log_params()
        path, lp = viterbi(log_pi, log_A, self._log_emission(X, self._omega(style)))
        return lp, path

    def component_means(self, style=None) -> np.ndarray:
        """Z_jm Omega at style theta, (N, M, D)."""
        self._check_fitted()
        return em.component_means(self.means_, self._omega(style))

    def state_means(self, style=None, mode: str = "dominant") -> np.ndarray:
        """One mean pose per state at style theta, (N, D).

        Parameters
        ----------
        mode : {"dominant", "weighted"}
            ``"dominant"``: the mean of each state's heaviest component;
            ``"weighted"``: the mixture mean sum_m w_jm Z_jm Omega.
        """
        mu = self.component_means(style)
        if mode == "dominant":
            return mu[np.arange(len(mu)), np.argmax(self.weights_, axis=1)]
        if mode == "weighted":
            return np.einsum("nm,nmd->nd", self.weights_, mu)
        raise ValueError(f"mode must be 'dominant' or 'weighted'; got {mode!r}")

    def estimate_style(self, X, init=None, n_iter: int = 100, tol: float = 1e-8, bound: float = 1.0):
        """The style theta that maximises the likelihood of ``X`` (EM over theta), within
        ``bound`` training spans of the training range.

        See :func:`sdtg.model.style_estimation.estimate_style`.

        Returns
        -------
        theta : ndarray (P,)
        log_likelihood : float
        """
        from sdtg.model.style_estimation import estimate_style
        return estimate_style(self, X, init=init, n_iter=n_iter, tol=tol, bound=bound)

    def sample(self, n: int, style=None, random_state=None):
        """Draw a sequence from the model at style theta.

        Returns
        -------
        X : ndarray (n, D)
        states : ndarray of int (n,)
        """
        self._check_fitted()
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral) or n < 1:
            raise ValueError(f"n must be an integer >= 1; got {n!r}")
        omega = self._omega(style)
        rng = np.random.default_rng(random_state)
        N, M = self.weights_.shape
        cum_A = np.cumsum(self.transmat_, axis=1)
        u = rng.random(n)
        states = np.empty(n, dtype=int)
        states[0] = min(int(np.searchsorted(np.cumsum(self.startprob_), u[0], side="right")), N - 1)
        for t in range(1, n):  # a Markov chain: each draw needs the previous state
            states[t] = min(int(np.searchsorted(cum_A[states[t - 1]], u[t], side="right")), N - 1)
        cum_w = np.cumsum(self.weights_, axis=1)[states]
        comps = np.minimum((cum_w <= rng.random(n)[:, None]).sum(axis=1), M - 1)
        mu = em.component_means(self.means_, omega)
        X = mu[states, comps].copy()
        for j in range(N):
            for m in range(M):
                idx = np.flatnonzero((states == j) & (comps == m))
                if len(idx):
                    X[idx] += self.covariances_[j][m].sample(len(idx), rng)
        return X, states

    # ------------------------------------------------------------------ construction, io
    @classmethod
    def from_params(cls, startprob, transmat, weights, means, covariances, structure="full",
                    **hyperparameters) -> "StyleHMM":
        """A model from given parameters (no fitting).

        Parameters
        ----------
        startprob : array (N,)
        transmat : array (N, N)
        weights : array (N, M)
        means : array (N, M, D, P+1)
            Z_jm = [W_jm, mu_jm]; P = 0 (shape (N, M, D, 1)) is a style-free model.
        covariances : array or nested list
            ``structure="full"``: dense (N, M, D, D).  ``structure="diag"``: variances
            (N, M, D) or diagonal matrices (N, M, D, D).  Any structure: N lists of M
            :class:`~sdtg.structure.StructuredGaussian`.
        structure : str
        **hyperparameters
            Other constructor arguments (``n_iter``, ``random_state``, ...).

        Raises
        ------
        ValueError
            On inconsistent shapes or probabilities that do not sum to 1.
        SingularCovarianceError
            On a covariance that is not positive definite.
        """
        startprob = np.asarray(startprob, dtype=float)
        transmat = np.asarray(transmat, dtype=float)
        weights = np.asarray(weights, dtype=float)
        means = np.asarray(means, dtype=float)
        if means.ndim != 4:
            raise ValueError(f"means must have shape (N, M, D, P+1); got {means.shape}")
        N, M, D, P1 = means.shape
        for name, a, shape in (("startprob", startprob, (N,)), ("transmat", transmat, (N, N)),
                               ("weights", weights, (N, M))):
            if a.shape != shape:
                raise ValueError(f"{name} must have shape {shape} (from means {means.shape}); got {a.shape}")
            if not np.isfinite(a).all() or (a < 0).any() or not np.allclose(a.sum(axis=-1), 1.0, atol=1e-8):
                raise ValueError(f"{name} must be finite, non-negative, and sum to 1 along its last axis")
        if not np.isfinite(means).all():
            raise ValueError("means contains NaN or inf")
        covs = _covariances_from(covariances, structure, N, M, D)
        model = cls(n_states=N, n_mix=M, structure=structure, **hyperparameters)
        model.startprob_, model.transmat_, model.weights_ = startprob, transmat, weights
        model.means_, model.covariances_ = means, covs
        model.n_features_in_, model.n_style_ = D, P1 - 1
        model.history_, model.converged_, model.n_iter_ = [], False, 0
        model.ridge_uses_, model.n_empty_reseeds_, model.floor_uses_, model.failure_ = 0, 0, 0, None
        model.n_covariance_keeps_ = 0
        return model

    def save(self, path):
        """Write the model as ``<path>.npz`` (arrays) + ``<path>.json`` (metadata); no pickle.

        Returns
        -------
        (npz_path, json_path)
        """
        return save_model(self, path)

    @classmethod
    def load(cls, path) -> "StyleHMM":
        """Read a model written by :meth:`save` (raises ValueError naming a bad file)."""
        return load_model(path, cls)


def _expected_loglik(g: StructuredGaussian, S: np.ndarray) -> float:
    """Per-frame expected log N(r; 0, Sigma) under residual scatter S, less the 2 pi term."""
    return -0.5 * (g.logdet_ + float(np.sum(g.precision_ * S)))


def _covariances_from(covariances, structure, N, M, D):
    """Nested list of StructuredGaussian from dense/diagonal arrays or a nested list."""
    if isinstance(covariances, (list, tuple)) and covariances and \
            isinstance(covariances[0], (list, tuple)) and covariances[0] and \
            isinstance(covariances[0][0], StructuredGaussian):
        if len(covariances) != N or any(len(row) != M for row in covariances):
            raise ValueError(f"covariances must be {N} lists of {M} StructuredGaussian")
        for row in covariances:
            for g in row:
                if not isinstance(g, StructuredGaussian) or g.dim != D:
                    raise ValueError(f"every covariance must be a StructuredGaussian of dimension {D}")
        return [list(row) for row in covariances]
    C = np.asarray(covariances, dtype=float)
    if structure == "diag" and C.shape == (N, M, D):
        C = C[..., None] * np.eye(D)
    if C.shape != (N, M, D, D):
        raise ValueError(f"covariances must have shape {(N, M, D, D)}"
                         + (f" or {(N, M, D)}" if structure == "diag" else "") + f"; got {C.shape}")
    if structure == "full":
        return [[StructuredGaussian.from_dense(C[j, m]) for m in range(M)] for j in range(N)]
    if structure == "diag":
        off = C * (1 - np.eye(D))
        if np.any(off != 0):
            raise ValueError("structure='diag' needs diagonal covariances; found off-diagonal entries")
        return [[StructuredGaussian("diag", D, [np.array([d]) for d in range(D)], [],
                                    [C[j, m, d, d].reshape(1, 1) for d in range(D)], [])
                 for m in range(M)] for j in range(N)]
    raise ValueError(f"dense covariances are accepted for structure 'full' or 'diag'; for "
                     f"{structure!r} pass N lists of M StructuredGaussian")
