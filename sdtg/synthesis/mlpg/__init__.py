"""Maximum-likelihood parameter generation: the trajectory a StyleHMM finds most likely.

Given the frame-level state sequence q_1..q_T (and component sequence, or EM over it),
find the pose trajectory that maximises (Tokuda et al., "Speech parameter generation
algorithms for HMM-based speech synthesis", ICASSP 2000; Brand & Hertzmann, "Style
machines", SIGGRAPH 2000)

    L(x) = sum_t log N(y_t; mu_q(t)(theta), Sigma_q(t)),        y = W x,

where x holds every *non-velocity* dimension of every frame and W fills in each velocity
dimension as the encoder defines it.  Setting the gradient to zero gives the normal equations

    (W' P W) x = W' P mu,

with P block-diagonal in time, frame t's block the precision of its component.  The solve
is split into its steps, one module each:

* :mod:`~sdtg.synthesis.mlpg.windows` -- the unknowns and the difference windows W (the
  static/velocity layout; the exp-map joints' right Jacobians);
* :mod:`~sdtg.synthesis.mlpg.precisions` -- each component's sparse (marginal) precision;
* :mod:`~sdtg.synthesis.mlpg.normal_equations` -- W' P W and W' P mu, sparse or banded;
* :mod:`~sdtg.synthesis.mlpg.band` -- LAPACK's lower banded storage filled from dense per-frame
  blocks (the relinearised system and the penalties' Gauss-Newton blocks, no ``scipy.sparse``);
* :mod:`~sdtg.synthesis.mlpg.solvers` -- their O(T) solve with the frame-0 anchor fixed;
* :mod:`~sdtg.synthesis.mlpg.penalties` -- the hooks for extra costs (planted feet, the floor)
  and exact quadratic priors (the states' accelerations);
* :mod:`~sdtg.synthesis.mlpg.fixed_point` -- relinearisation of the Jacobians and penalties,
  and EM over the component sequence;
* :mod:`~sdtg.synthesis.mlpg.trajectory` -- :func:`mlpg_trajectory`, composing them.

Mixtures: ``"dominant"`` takes each state's heaviest component; ``"em"`` alternates the
component posteriors with the solve, which never lowers the mixture log-likelihood.

``free_static`` dimensions are marginalised out of every frame's Gaussian (their own mean is
ignored, their velocity partner still constrains them) and pinned at frame 0 by an anchor:
a global root position then integrates its velocity instead of being pulled to the
absolute position means.

``exp_maps``: the encoder's joint velocity is the body-frame angular velocity
w = rotvec(R_t^-1 R_{t+1}) / dt, which is d rot/dt only for a fixed rotation axis (on the shared
Bandai walks the two differ by 1.2 rad/s RMS, 66% of the RMS |w|).  For the listed exp-map triples the
relation is w_t = J_r(m_t) (r_{t+1} - r_t) / dt, J_r the right Jacobian of SO(3) at the step's
midpoint (0.002 rad/s RMS from the encoder's w there), frozen at the previous solution and
iterated to a fixed point; each iteration is the same kind of banded solve.
"""
from sdtg.synthesis.mlpg.penalties import Penalty, PenaltySum, Prior
from sdtg.synthesis.mlpg.precisions import marginal_precision, structured_precision
from sdtg.synthesis.mlpg.solvers import SOLVERS
from sdtg.synthesis.mlpg.trajectory import MIXTURE_MODES, mlpg_trajectory, trajectory_log_likelihood
from sdtg.synthesis.mlpg.windows import DifferenceWindows, difference_velocities

__all__ = ["MIXTURE_MODES", "SOLVERS", "DifferenceWindows", "Penalty", "PenaltySum", "Prior",
           "difference_velocities", "marginal_precision", "mlpg_trajectory", "structured_precision", "trajectory_log_likelihood"]
