"""Stylized mixture emissions: b_j(x | theta) = sum_m w_jm N(x; Z_jm Omega, Sigma_jm) (DESIGN section 1).

Shapes used throughout (N states, M components, D features, P style dimensions, T frames):

- ``omega``  (T, P+1): Omega = [theta; 1] for every frame (a sequence's style, repeated);
- ``weights`` (N, M): mixture weights w_jm, rows sum to 1;
- ``means``  (N, M, D, P+1): Z_jm = [W_jm, mu_jm];
- ``covariances``: N lists of M :class:`~sdtg.structure.gaussian.StructuredGaussian`;
- ``resp``   (T, N, M): gamma_t(j, m), the component responsibilities of the E-step.

The M-step pieces here are the regression for Z_jm and the residual scatter S_jm whose
structured fit is Sigma_jm; the HMM parts (pi, A) live in :mod:`sdtg.model.hmm`.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import blas

from sdtg.structure.gaussian import LOG_2PI

#: A component's style Gram matrix (in standardised style units) whose reciprocal
#: condition number is below this is degenerate: it saw fewer than P+1 affinely
#: independent styles with weight, and Z_jm is not identified without a ridge.
GRAM_RCOND = 1e-10


def style_design(styles: np.ndarray) -> np.ndarray:
    """Omega = [theta; 1] for each row of ``styles`` (K, P) -> (K, P+1)."""
    styles = np.asarray(styles, dtype=float)
    return np.concatenate([styles, np.ones((len(styles), 1))], axis=1)


def component_means(means: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Z_jm Omega for one style: ``means`` (N, M, D, P+1), ``omega`` (P+1,) -> (N, M, D)."""
    return means @ np.asarray(omega, dtype=float)


def style_runs(omega: np.ndarray):
    """Runs of frames sharing one Omega row: (starts, stops), or None if there are many.

    Training and scoring data are sequences of one style each, so Z_jm Omega_t takes one
    value per sequence: a residual is then X minus a broadcast row, with no (T, P+1) x
    (P+1, D) product per component.  Per-frame styles (more than T / 64 runs) return None
    and take the general product.
    """
    T = len(omega)
    if T < 2:
        return (np.zeros(1, dtype=int), np.full(1, T)) if T else None
    change = np.flatnonzero((omega[1:] != omega[:-1]).any(axis=1)) + 1
    if len(change) + 1 > max(1, T // 64):
        return None
    return np.r_[0, change], np.r_[change, T]


def _residuals_into(out, base, omega, Z, runs, columns=False):
    """``out`` = base - Omega Z^T (rows, (T, D)) or base - Z Omega^T (``columns``, (D, T))."""
    if runs is None:
        if columns:
            np.matmul(Z, omega.T, out=out)
        else:
            np.matmul(omega, Z.T, out=out)
        return np.subtract(base, out, out=out)
    starts, stops = runs
    mu = omega[starts] @ Z.T                           # (n_runs, D): one mean per run
    for k, (a, b) in enumerate(zip(starts.tolist(), stops.tolist())):
        if columns:
            np.subtract(base[:, a:b], mu[k][:, None], out=out[:, a:b])
        else:
            np.subtract(base[a:b], mu[k], out=out[a:b])
    return out


def _run_means(runs, omega, Z):
    """Run id of every frame (T,) and Z_c Omega of every component c and run (C, n_runs, D)."""
    starts, stops = runs
    run_id = np.repeat(np.arange(len(starts)), stops - starts)
    N, M, D, P1 = Z.shape
    mu = np.einsum("cdp,rp->crd", Z.reshape(N * M, D, P1), omega[starts])
    return run_id, np.ascontiguousarray(mu)


def component_log_likelihoods(X, omega, weights, means, covariances) -> np.ndarray:
    """log w_jm + log N(x_t; Z_jm Omega_t, Sigma_jm) for every frame, state and component.

    Parameters
    ----------
    X : ndarray (T, D)
    omega : ndarray (T, P+1)
        Omega of each frame's sequence.
    weights : ndarray (N, M)
    means : ndarray (N, M, D, P+1)
    covariances : list of list of StructuredGaussian

    Returns
    -------
    ndarray (T, N, M)
        ``-inf`` where a weight is exactly zero.

    Notes
    -----
    Each density is evaluated from its structure's own precision
    (:meth:`StructuredGaussian.logpdf_rotated` / ``logpdf_columns``): the nonzeros only
    for a tree or DTG, one Cholesky product for a dense one, the diagonal for diag.  The
    residuals X - Omega Z^T are formed per sequence as X minus one broadcast row
    (:func:`style_runs`) in one reused buffer.  They are not shared with the M-step's
    :func:`residual_scatters`: that would keep N M residual blocks (N M T D floats) alive
    between the steps to save one broadcast subtraction per component.
    """
    N, M = weights.shape
    X = np.asarray(X, dtype=float)
    omega = np.asarray(omega, dtype=float)
    out = np.empty((len(X), N, M))
    with np.errstate(divide="ignore"):
        log_w = np.log(weights)
    # One (T, D) residual buffer reused by every component: vectorised over frames, the
    # memory stays O(T D) however many components there are, and no fresh pages are
    # faulted in per component.  Gaussians in a rotated basis (PCA: one basis U shared
    # by all components) get (X - Omega Z^T) U = X U - Omega (U^T Z)^T, so X is rotated
    # once, not once per component.
    runs = style_runs(omega)
    if runs is not None and all(g.basis is None and g._quadratic_plan()[0] == "diag"
                                for row in covariances for g in row):
        # Diagonal densities: one compiled pass over X for all components.
        from sdtg.structure.kernels import diag_quadratics
        run_id, mu = _run_means(runs, omega, means)
        prec = np.stack([g._quadratic_plan()[1] for row in covariances for g in row])
        logdet = np.array([g.logdet_ for row in covariances for g in row])
        quad = diag_quadratics(X, run_id, mu, prec)
        D = X.shape[1]
        return log_w + (-0.5 * (D * LOG_2PI + logdet + quad)).reshape(len(X), N, M)
    buf = bufT = XT = None
    rotated = []                     # (basis, X @ basis, its transpose or None)
    for j in range(N):
        for m in range(M):
            g = covariances[j][m]
            Zjm = means[j, m]
            if g.basis is None:
                base = X
            else:
                for k, (U, XU, XUt) in enumerate(rotated):
                    if U is g.basis or np.array_equal(U, g.basis):
                        break
                else:
                    k, U, XU, XUt = len(rotated), g.basis, X @ g.basis, None
                    rotated.append((U, XU, XUt))
                base, Zjm = XU, U.T @ Zjm
            if g.prefers_columns:
                # Residuals as columns (D, T) for the sparse kernel: (X^T - Z Omega^T).
                if g.basis is None:
                    if XT is None:
                        XT = np.ascontiguousarray(X.T)
                    baseT = XT
                else:
                    if rotated[k][2] is None:
                        rotated[k] = (U, XU, np.ascontiguousarray(XU.T))
                    baseT = rotated[k][2]
                if bufT is None:
                    bufT = np.empty(X.shape[::-1])
                _residuals_into(bufT, baseT, omega, Zjm, runs, columns=True)
                out[:, j, m] = log_w[j, m] + g.logpdf_columns(bufT)
            else:
                if buf is None:
                    buf = np.empty(X.shape)
                _residuals_into(buf, base, omega, Zjm, runs)
                out[:, j, m] = log_w[j, m] + g.logpdf_rotated(buf, overwrite=True)
    return out


def mixture_log_likelihoods(log_comp: np.ndarray) -> np.ndarray:
    """log b_j(x_t) = logsumexp_m of the component terms: (T, N, M) -> (T, N).

    Shifted by each row's maximum (exact for gaps of any size); all ``-inf`` gives
    ``-inf``, a ``+inf`` gives ``+inf``, a NaN gives NaN, as :func:`scipy.special.logsumexp`
    -- written out because its generic version costs several times more at M = 2.
    """
    log_comp = np.asarray(log_comp, dtype=float)
    top = log_comp.max(axis=2)
    shift = np.where(np.isfinite(top), top, 0.0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return shift + np.log(np.exp(log_comp - shift[:, :, None]).sum(axis=2))


def component_responsibilities(gamma: np.ndarray, log_comp: np.ndarray,
                               log_emission: np.ndarray) -> np.ndarray:
    """gamma_t(j, m) = gamma_t(j) w_jm N_jm(x_t) / b_j(x_t)  (paper eq. 8).

    Parameters
    ----------
    gamma : ndarray (T, N)
    log_comp : ndarray (T, N, M)
    log_emission : ndarray (T, N)

    Returns
    -------
    ndarray (T, N, M)
    """
    # log_emission is finite wherever log_comp has a finite entry, so no inf - inf here.
    with np.errstate(invalid="ignore"):
        within = np.exp(log_comp - log_emission[:, :, None])
    within[~np.isfinite(within)] = 0.0
    return gamma[:, :, None] * within


def regress_means(resp: np.ndarray, X: np.ndarray, omega: np.ndarray, ridge: float,
                  style_scale: np.ndarray | None = None):
    """Weighted least squares for every Z_jm: [sum gamma x Omega^T][sum gamma Omega Omega^T]^-1.

    Figure 4's update for Z_jm.  The Gram matrix of a component is degenerate when the
    component has seen fewer than P+1 affinely independent styles with weight (e.g. both
    of its sequences' frames come from one training style).  Such a Gram matrix, judged by
    its reciprocal condition number in standardised style units (below
    :data:`GRAM_RCOND`), gets a ridge ``ridge * lambda_max`` on the style-slope entries
    only: the minimiser then sets the unidentified slopes to zero and leaves the fitted
    mean at the styles actually seen unchanged.  Every such use is returned to the caller
    to count and report.

    Parameters
    ----------
    resp : ndarray (T, N, M)
        Component responsibilities.
    X : ndarray (T, D)
    omega : ndarray (T, P+1)
    ridge : float
        Relative ridge (> 0) used only for degenerate components.
    style_scale : ndarray (P,), optional
        Typical size of each style dimension (e.g. its spread over the training
        sequences); makes the degeneracy test independent of style units.  Default 1.

    Returns
    -------
    Z : ndarray (N, M, D, P+1)
    degenerate : ndarray of bool (N, M)
        Components whose Gram matrix needed the ridge.
    """
    P1 = omega.shape[1]
    scale = np.ones(P1)
    if style_scale is not None:
        scale[:-1] = np.where(np.asarray(style_scale) > 0, style_scale, 1.0)
    om = omega / scale                                   # standardised Omega'
    # A' = sum_t gamma x Omega'^T, G' = sum_t gamma Omega' Omega'^T, for all (j, m) at once.
    A = np.einsum("tnm,td,tp->nmdp", resp, X, om, optimize=True)
    G = np.einsum("tnm,tp,tq->nmpq", resp, om, om, optimize=True)
    G = 0.5 * (G + np.swapaxes(G, -1, -2))
    w = np.linalg.eigvalsh(G)                            # (N, M, P+1), ascending
    wmax = w[..., -1]
    with np.errstate(divide="ignore", invalid="ignore"):
        rcond = np.where(wmax > 0, w[..., 0] / wmax, 0.0)
    degenerate = rcond < GRAM_RCOND
    if degenerate.any():
        slope = np.ones(P1)
        slope[-1] = 0.0                                  # never shrink the intercept mu_jm
        G = G + (degenerate * ridge * np.maximum(wmax, np.finfo(float).tiny))[..., None, None] \
            * np.diag(slope)
    # Z' = A' G'^-1  <=>  G' Z'^T = A'^T  (G' symmetric); then undo the standardisation.
    Zs = np.swapaxes(np.linalg.solve(G, np.swapaxes(A, -1, -2)), -1, -2)
    return Zs / scale, degenerate


def residual_scatters(resp: np.ndarray, X: np.ndarray, omega: np.ndarray, Z: np.ndarray,
                      diagonal: bool = False):
    """S_jm = sum gamma (x - Z_jm Omega)(x - Z_jm Omega)^T / sum gamma  (Figure 4, Sigma_jm).

    Computed from the residuals themselves rather than from expanded moments: pose
    features such as the root position have means far larger than their spread, and
    sum(gamma x x^T) - mean mean^T would cancel away the digits that decide whether a
    covariance is singular.

    Each scatter is one rank-T update ``A^T A`` with ``A = sqrt(gamma) R`` (BLAS ``syrk``:
    half the multiplications of a general product, and exactly symmetric); frames of zero
    responsibility are dropped first.  With ``diagonal=True`` (the diagonal structure,
    which reads nothing else) only the weighted squares are formed -- O(T D) instead of
    O(T D^2) -- and the off-diagonal entries are exactly 0.

    Parameters
    ----------
    resp : ndarray (T, N, M)
    X : ndarray (T, D)
    omega : ndarray (T, P+1)
    Z : ndarray (N, M, D, P+1)
    diagonal : bool
        Compute only the diagonal of each scatter.

    Returns
    -------
    S : ndarray (N, M, D, D)
    totals : ndarray (N, M)
        sum_t gamma_t(j, m), the effective frame count of each component.
    """
    _, N, M = resp.shape
    D = X.shape[1]
    totals = resp.sum(axis=0)
    S = np.zeros((N, M, D, D))
    runs = style_runs(omega)
    if diagonal and runs is not None:
        # Squares only, one compiled pass over X for all components.
        from sdtg.structure.kernels import diag_scatters
        run_id, mu = _run_means(runs, omega, Z)
        sq = diag_scatters(X, run_id, mu, resp.reshape(len(X), N * M)).reshape(N, M, D)
        S = np.zeros((N, M, D, D))
        np.einsum("nmii->nmi", S)[:] = sq / totals[..., None]
        return S, totals
    buf = np.empty(X.shape)          # one residual buffer shared by all components
    for j in range(N):
        for m in range(M):
            w = resp[:, j, m]
            used = np.flatnonzero(w > 0)
            n = len(used)
            if n == len(w):
                R = _residuals_into(buf, X, omega, Z[j, m], runs)
            else:
                # Frames a component does not see add exactly 0: residuals of the others only.
                R = np.take(X, used, axis=0, out=buf[:n])
                w = w[used]
                if runs is None:
                    R -= omega[used] @ Z[j, m].T
                else:
                    starts, stops = runs
                    mu = omega[starts] @ Z[j, m].T
                    lo, hi = np.searchsorted(used, starts), np.searchsorted(used, stops)
                    for k, (a, b) in enumerate(zip(lo.tolist(), hi.tolist())):
                        if b > a:
                            R[a:b] -= mu[k]
            if diagonal:
                np.square(R, out=R)
                np.einsum("ii->i", S[j, m])[:] = (w @ R) / totals[j, m]
            else:
                S[j, m] = weighted_gram(R, w, overwrite=True) / totals[j, m]
    return S, totals


def weighted_gram(R: np.ndarray, w: np.ndarray, overwrite: bool = False) -> np.ndarray:
    """sum_t w_t r_t r_t^T = (sqrt(w) R)^T (sqrt(w) R) by one ``syrk``, symmetrised exactly.

    Parameters
    ----------
    R : ndarray (T, D), C-contiguous
    w : ndarray (T,), non-negative
    overwrite : bool
        Allow ``R`` to be scaled in place (scratch space).

    Returns
    -------
    ndarray (D, D)
    """
    D = R.shape[1]
    if len(R) == 0:
        return np.zeros((D, D))
    A = np.multiply(R, np.sqrt(w)[:, None], out=R if overwrite else None)
    # A (T, D) in C order is A^T (D, T) in Fortran order: syrk(A^T) = A^T A, no copy.
    upper = blas.dsyrk(1.0, A.T, trans=0, lower=0)
    return np.triu(upper) + np.triu(upper, 1).T
