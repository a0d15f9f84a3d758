"""The HMM/Mix-SDTG model: stylized mixture emissions, StyleHMM (EM, scoring, decoding), mpmath referee."""
from sdtg.model import io as _io
from sdtg.model.forward_backward import backward, forward, forward_backward, posteriors, viterbi
from sdtg.model.hmm import StyleHMM
from sdtg.model.io import save_model
from sdtg.model.reference import forward_loglik_mpmath, naive_forward_float64


def load_model(path, cls=None):
    """Read a model written by :func:`save_model` (see :func:`sdtg.model.io.load_model`).

    Parameters
    ----------
    path : str or Path
    cls : type, optional
        The class to build; default :class:`StyleHMM`.
    """
    return _io.load_model(path, StyleHMM if cls is None else cls)


__all__ = ["StyleHMM", "forward", "backward", "posteriors", "forward_backward", "viterbi",
           "save_model", "load_model", "forward_loglik_mpmath", "naive_forward_float64"]
