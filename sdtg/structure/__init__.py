"""Structured covariances as junction trees: full, diag, Chow-Liu tree, DTG, PCA (DESIGN section 2)."""
from sdtg.exceptions import SingularCovarianceError
from sdtg.structure.base import CovarianceLearner, DiagonalCovariance, FullCovariance
from sdtg.structure.dtg import DTGCovariance
from sdtg.structure.gaussian import StructuredGaussian
from sdtg.structure.pca import PCACovariance
from sdtg.structure.tree import ChowLiuCovariance

STRUCTURES = {
    "full": FullCovariance,
    "diag": DiagonalCovariance,
    "tree": ChowLiuCovariance,
    "dtg": DTGCovariance,
    "pca": PCACovariance,
}


def make_covariance(name: str, **options) -> CovarianceLearner:
    """The covariance learner called ``name`` (one of :data:`STRUCTURES`), configured by ``options``."""
    try:
        cls = STRUCTURES[name]
    except KeyError:
        raise ValueError(f"unknown structure {name!r}; expected one of {sorted(STRUCTURES)}") from None
    return cls(**options)


__all__ = ["STRUCTURES", "make_covariance", "CovarianceLearner", "FullCovariance", "DiagonalCovariance",
           "ChowLiuCovariance", "DTGCovariance", "PCACovariance", "StructuredGaussian",
           "SingularCovarianceError"]
