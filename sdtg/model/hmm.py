"""StyleHMM: the HMM/Mix-SDTG of Wang, Liu & Zhou, fitted by EM (paper II.B-C, DESIGN section 1).

N hidden states; state j emits a mixture of M stylized structured Gaussians

    b_j(x | theta) = sum_m w_jm N(x; Z_jm Omega, Sigma_jm),   Omega = [theta; 1],

where every training sequence k carries its own known style theta_k (P dims).  Sigma_jm is
a junction-tree Gaussian from :mod:`sdtg.structure` (full, diag, tree, dtg, pca) learned on
the style residuals x - Z_jm Omega.

This module is the emission family: the hooks :class:`sdtg.model.base.BaseStyleHMM` calls
(after hmmlearn's ``BaseHMM``), which runs EM and inference.  One iteration = M-step then E-step:

- E-step: exact log-space forward-backward over all sequences at once (:mod:`sdtg.model.forward_backward`),
  giving gamma_kt(j), the time-summed xi_k(i, j) and, here, the component responsibilities
  gamma_kt(j, m) (paper eq. 8).
- M-step (paper Figure 4): pi_j ∝ sum_k gamma_k1(j); a_ij ∝ sum xi(i, j);
  w_jm ∝ sum gamma(j, m); Z_jm by weighted least squares; S_jm the weighted residual
  scatter; Sigma_jm = the structure learner's fit of S_jm, kept only if it does not
  lower the EM objective (a generalised-EM safeguard, see :class:`StyleHMM` Notes).

``params`` / ``init_params`` (letters s, t, w, m, c) freeze parameters or warm-start from given
ones.  The initial labels are :mod:`sdtg.model.init`'s, the history, stopping rule and
monotonicity check :class:`sdtg.model.convergence.ConvergenceMonitor`'s, given parameters are
checked by :mod:`sdtg.model.parameters`, and files are read and written by :mod:`sdtg.model.io`
(:func:`sdtg.model.load_model` and :meth:`StyleHMM.save`).

Failures are results (:mod:`sdtg.exceptions`): a singular covariance block, a NaN/inf
log-likelihood or a log-likelihood that falls beyond round-off stops the fit with an
exception, after the history so far and the exception (``failure_``) are stored on the model.
"""
from __future__ import annotations

import numbers

import numpy as np

from sdtg.choices import COVARIANCE_TYINGS  # noqa: F401  (defined there: checked without numpy)
from sdtg.model import emissions as em
from sdtg.model.base import BaseStyleHMM
from sdtg.model.covariance_update import fit_covariances, log_prior
from sdtg.model.init import INIT_METHODS, initial_labels
from sdtg.model.parameters import check_means, check_probabilities, check_warm_start, covariances_from
from sdtg.model.sequences import as_sequence_list
from sdtg.structure import STRUCTURES, make_covariance

#: A component whose total responsibility (effective frame count) falls below this is
#: empty and is re-seeded before the M-step (counted in ``n_empty_reseeds_``).
EMPTY_COMPONENT_WEIGHT = 1e-3

#: A component that takes more than this share of its responsibility from one training style
#: value has an unidentified style slope W_jm (counted in ``unidentified_components_``).
UNIDENTIFIED_SHARE = 0.95

#: Every parameter letter, the default of ``params`` and ``init_params``.
ALL_PARAMETERS = "stwmc"

__all__ = ["StyleHMM", "EMPTY_COMPONENT_WEIGHT", "UNIDENTIFIED_SHARE", "COVARIANCE_TYINGS",
           "INIT_METHODS", "ALL_PARAMETERS"]


class StyleHMM(BaseStyleHMM):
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
        ``regularization``, ``max_condition``, ``shrinkage``, ``n_components`` for ``"pca"``).
        ``shrinkage`` kappa > 0 puts an inverse-Wishart prior of kappa pseudo-frames toward
        the pooled feature variances on every Sigma_jm (:mod:`sdtg.structure.prior`): EM then
        maximises the log posterior, recorded as ``log_likelihood`` + ``log_prior`` in
        :attr:`history_`.  :func:`sdtg.model.shrinkage_selection.choose_shrinkage` picks kappa on
        held-back frames of the training sequences.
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
    params : str, default "stwmc"
        The parameters EM updates, as hmmlearn's letters: ``s`` startprob, ``t`` transmat,
        ``w`` weights, ``m`` means (Z_jm, slope and offset together), ``c`` covariances.  A
        parameter left out stays exactly as initialised (or given) through the fit; every
        remaining update is still an exact or generalised M-step given the frozen ones, so the
        log-likelihood never decreases.
    init_params : str, default "stwmc"
        The parameters the fit initialises (from the initial labels).  The others are kept
        from the attributes already set (a warm start: e.g. ``init_params=""`` continues EM
        from a fitted model's parameters exactly where it stopped); one that is not set is
        initialised anyway, as in hmmlearn.  Kept parameters are checked against the training
        data (shapes, probabilities) before any work.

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


    PARAMETER_LETTERS = {"s": "startprob_", "t": "transmat_", "w": "weights_", "m": "means_",
                         "c": "covariances_"}

    def __init__(self, n_states=4, n_mix=2, structure="dtg", n_iter=50, tol=1e-4, random_state=None,
                 init="kmeans", structure_options=None, groups=None, ridge=1e-6,
                 monotone_tolerance=1e-8, verbose=False, callback=None, covariance_tying="none",
                 params=ALL_PARAMETERS, init_params=ALL_PARAMETERS):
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
        self.params = params
        self.init_params = init_params

    # ------------------------------------------------------------------ hyper-parameters
    _PARAM_NAMES = ("n_states", "n_mix", "structure", "n_iter", "tol", "random_state", "init",
                    "structure_options", "groups", "ridge", "monotone_tolerance", "verbose",
                    "callback", "covariance_tying", "params", "init_params")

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
        self._check_parameter_letters()

    def _make_learner(self):
        try:
            return make_covariance(self.structure, groups=self.groups, **(self.structure_options or {}))
        except TypeError as e:  # an option the learner does not take
            raise ValueError(f"structure_options {self.structure_options!r} not accepted by "
                             f"structure {self.structure!r}: {e}") from None

    def _monitor_label(self) -> str:
        return f"StyleHMM[{self.structure}]"

    def _log_prior(self):
        """sum_jm log p(Sigma_jm) under the structure's prior (``structure_options["shrinkage"]``)."""
        return log_prior(self.learner_, self.covariances_, self.covariance_tying == "state")

    # ------------------------------------------------------------------ fit hooks (BaseStyleHMM)
    def _check_fit(self, X, styles):
        """Everything a fit needs that the data and hyper-parameters can refuse, before any work.

        Returns the letters of the parameters to initialise and the others' checked values.
        """
        self._make_learner()          # refuses structure options the learner does not take
        N, M = int(self.n_states), int(self.n_mix)
        if len(X) < N * M:
            raise ValueError(f"n_states * n_mix = {N * M} components exceed the {len(X)} training "
                             f"frames")
        fresh = self._letters_to_initialise()
        given = "".join(k for k in self.PARAMETER_LETTERS if k not in fresh)
        return fresh, check_warm_start(self, given, X.shape[1], styles.shape[1])

    def _begin_fit(self, X):
        self.ridge_uses_, self.n_empty_reseeds_, self.floor_uses_ = 0, 0, 0
        self.n_covariance_keeps_ = 0
        self.learner_ = self._make_learner()
        self.learner_.prepare(X)

    def _init(self, X, omega, lengths, bounds, rng, fresh) -> dict:
        """Initial parameters of the letters ``fresh``: Figure 4's updates from the initial labels."""
        if not fresh:
            return {}                 # a warm start from given parameters: nothing to initialise
        floors = self.learner_.floor_uses_
        stats = self._initial_assignment(X, omega, lengths, bounds, rng)
        counts = self._update(stats, X, omega, iteration=0, letters=fresh)
        counts["floor_uses"] = self.learner_.floor_uses_ - floors
        return counts

    def _compute_log_likelihood(self, X, omega):
        """log b_j(x_t) (T, N) and the component terms log w_jm N_jm(x_t) (T, N, M) it sums."""
        log_comp = em.component_log_likelihoods(X, omega, self.weights_, self.means_, self.covariances_)
        return em.mixture_log_likelihoods(log_comp), log_comp

    def _accumulate_sufficient_statistics(self, stats, X, omega, gamma, log_b, terms):
        """Component responsibilities gamma_t(j, m) (paper eq. 8); the component terms for re-seeds."""
        stats["resp"] = em.component_responsibilities(gamma, terms, log_b)
        stats["log_comp"] = terms

    def _do_mstep(self, stats, X, omega, iteration) -> dict:
        """One EM iteration's M-step of the parameters in ``params``, after re-seeding empty components."""
        floors = self.learner_.floor_uses_
        reseeds = 0
        if set("wmc") & set(self.params):   # re-seeding moves only what the emission updates read
            reseeds = self._reseed_empty(stats["resp"], stats["log_comp"])
        counts = self._update(stats, X, omega, iteration, letters=self.params)
        counts["empty_reseeds"] = reseeds
        counts["floor_uses"] = self.learner_.floor_uses_ - floors
        return counts

    def _finish_fit(self, stats, styles, lengths):
        self.floor_uses_ = self.learner_.floor_uses_
        if stats is not None:
            self._diagnose_style(stats["resp"], styles, lengths)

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
    def _initial_assignment(self, X, omega, lengths, bounds, rng):
        """Hard responsibilities (T, N, M) and smoothed start/transition counts, as E-step statistics."""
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
        return {"resp": resp, "first": first, "trans": trans}

    def _update(self, stats, X, omega, iteration, letters) -> dict:
        """Figure 4's updates of the parameters named in ``letters``; the others stay as they are.

        Each update is the exact (pi, A, w, Z) or safeguarded (Sigma) maximiser given the
        others' current values, so freezing any of them keeps EM monotone.  Commits atomically.
        """
        resp = stats["resp"]
        N, M = resp.shape[1:]
        startprob, transmat = self._hmm_mstep(stats, letters)
        totals = resp.sum(axis=0)
        if "w" in letters:
            state_totals = totals.sum(axis=1, keepdims=True)
            prev_w = getattr(self, "weights_", np.full((N, M), 1.0 / M))
            with np.errstate(invalid="ignore", divide="ignore"):
                weights = np.where(state_totals > 0, totals / state_totals, prev_w)
        else:
            weights = self.weights_
        if "m" in letters:
            Z, degenerate = em.regress_means(resp, X, omega, float(self.ridge), self._style_scale)
        else:
            Z, degenerate = self.means_, np.zeros((N, M), dtype=bool)
        covs, keeps = (self._update_covariances(resp, X, omega, Z, iteration) if "c" in letters
                       else (self.covariances_, 0))
        self.startprob_, self.transmat_, self.weights_ = startprob, transmat, weights
        self.means_, self.covariances_ = Z, covs
        n_ridge = int(degenerate.sum())
        self.ridge_uses_ += n_ridge
        self.n_covariance_keeps_ += keeps
        return {"ridge_uses": n_ridge, "covariance_keeps": keeps}

    def _update_covariances(self, resp, X, omega, Z, iteration):
        """Sigma_jm fitted to the residual scatters about Z, each through the GEM safeguard."""
        return fit_covariances(self.learner_, resp, X, omega, Z, getattr(self, "covariances_", None),
                               tied=self.covariance_tying == "state",
                               diagonal=self.structure == "diag", iteration=iteration)

    # ------------------------------------------------------------------ emission-specific queries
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

    def estimate_style(self, X, init=None, n_iter: int = 100, tol: float = 1e-8, bound: float = 1.0,
                       lengths=None):
        """The style theta that maximises the likelihood of ``X`` (EM over theta), within
        ``bound`` training spans of the training range.

        See :func:`sdtg.model.style_estimation.estimate_style`.  For a list of sequences (or one
        array with ``lengths``) each sequence gets its own theta, estimated on its own.

        Returns
        -------
        theta : ndarray (P,); (K, P) for K sequences
        log_likelihood : float; ndarray (K,) for K sequences
        """
        from sdtg.model.style_estimation import estimate_style
        seqs, single = as_sequence_list(X, lengths)
        if single:
            return estimate_style(self, X, init=init, n_iter=n_iter, tol=tol, bound=bound)
        found = [estimate_style(self, x, init=init, n_iter=n_iter, tol=tol, bound=bound) for x in seqs]
        return np.array([theta for theta, _ in found]), np.array([ll for _, ll in found])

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

    # ------------------------------------------------------------------ construction, saving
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
        means = np.asarray(means, dtype=float)
        if means.ndim != 4:
            raise ValueError(f"means must have shape (N, M, D, P+1); got {means.shape}")
        N, M, D, P1 = means.shape
        origin = f"from means {means.shape}"
        startprob = check_probabilities("startprob", startprob, (N,), origin)
        transmat = check_probabilities("transmat", transmat, (N, N), origin)
        weights = check_probabilities("weights", weights, (N, M), origin)
        means = check_means(means, means.shape, origin)
        covs = covariances_from(covariances, structure, N, M, D)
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

        The counterpart of :func:`sdtg.model.load_model`, the one way to read it back.

        Returns
        -------
        (npz_path, json_path)
        """
        from sdtg.model.io import save_model   # io imports this module to build what it loads
        return save_model(self, path)

