"""The HMM/Mix-SDTG model: stylized mixture emissions, StyleHMM (EM, scoring, decoding), mpmath referee.

Files: ``model.save(path)`` writes a fitted :class:`StyleHMM`, :func:`load_model` (``path``)
reads it back -- the one way to load a model (see :func:`sdtg.model.io.load_model` for why and
for what it checks).
"""
from sdtg.model.forward_backward import backward, forward, forward_backward, posteriors, viterbi
from sdtg.model.hmm import StyleHMM
from sdtg.model.io import ModelFileError, load_model
from sdtg.model.reference import forward_loglik_mpmath, naive_forward_float64

__all__ = ["StyleHMM", "load_model", "ModelFileError", "forward", "backward", "posteriors",
           "forward_backward", "viterbi", "forward_loglik_mpmath", "naive_forward_float64"]
