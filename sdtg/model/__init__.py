"""The HMM/Mix-SDTG model: stylized mixture emissions, StyleHMM (EM, scoring, decoding), mpmath referee."""
from sdtg.model.forward_backward import backward, forward, forward_backward, posteriors, viterbi
from sdtg.model.hmm import StyleHMM
from sdtg.model.io import load_model, save_model
from sdtg.model.reference import forward_loglik_mpmath, naive_forward_float64

__all__ = ["StyleHMM", "forward", "backward", "posteriors", "forward_backward", "viterbi",
           "save_model", "load_model", "forward_loglik_mpmath", "naive_forward_float64"]
