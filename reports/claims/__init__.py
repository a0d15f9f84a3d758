"""The paper's claims, one module each, checked against the tracked runs by a stated rule.

Each claim is one module ``claim_<name>.py`` of this package, holding its verdict rule, its
evidence table(s) and its figure(s); the package finds them itself (:func:`claim_modules`), so
**adding a claim is adding one file**.  A claim module defines:

``NUMBER : int``
    Its row in the claims table; the claims are shown in this order (the paper's), and no two
    modules share a number.
``check(sources: reports.verdicts.ClaimSources) -> reports.verdicts.Claim``
    The verdict, its reason, the deciding number and the evidence rows, from the collected runs
    (``sources.data``) and, for claims that need them, the runs' fitted models (``sources.model``).
``blocks(claim) -> list``
    Its subsection of the report's Claims section, as :mod:`reports.document` blocks; usually
    :func:`reports.tables.claim_subsection` (heading, verdict, evidence table) with the
    claim's own tables and figures before or after.

Optionally, ``run_blocks(claim, builder) -> list``: blocks drawn from the runs' artifacts through
the :class:`reports.assembly.ReportBuilder`, shown right after ``blocks`` (claim 3: each
structure's motion over a long look, :mod:`reports.long_look`).

The verdict rule every claim follows (threshold against an interval, parts combined) is
:mod:`reports.verdicts`; intervals and the per-seed aggregation are :mod:`reports.stats`; which
runs a number is taken from (configurations, synthesis method) is :mod:`reports.selection`.

Today's claims (the paper's five):

1. :mod:`~reports.claims.claim_full_singular`: full Gaussians become singular on 120-D motion
   capture with few frames;
2. :mod:`~reports.claims.claim_dtg_learns`: the DTG learns without PCA;
3. :mod:`~reports.claims.claim_pca_tradeoff`: too few PCA dimensions cause foot skate or
   penetration, too many turn singular (with the comparison of structures per synthesis method);
4. :mod:`~reports.claims.claim_linear_interpolation`: style values interpolate the motion linearly;
5. :mod:`~reports.claims.claim_float64`: log-space float64 is as accurate as arbitrary precision
   (computed at build time from the models, :mod:`reports.float64_vs_mpmath`).
"""
from __future__ import annotations

import importlib
import pkgutil
from functools import lru_cache
from types import ModuleType

#: Modules of this package whose name starts so are claims.
MODULE_PREFIX = "claim_"
#: What a claim module must define (see the package docstring).
REQUIRED = ("NUMBER", "check", "blocks")


@lru_cache(maxsize=None)
def claim_modules() -> tuple[ModuleType, ...]:
    """Every claim module of the package (``claim_*.py``), ordered by its ``NUMBER``.

    Raises
    ------
    TypeError
        A claim module lacks ``NUMBER``, ``check`` or ``blocks``, or its ``NUMBER`` is not an int.
    ValueError
        Two claim modules share a ``NUMBER``.
    """
    found = []
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if not info.name.startswith(MODULE_PREFIX):
            continue
        module = importlib.import_module(f"{__name__}.{info.name}")
        missing = [name for name in REQUIRED if not hasattr(module, name)]
        if missing:
            raise TypeError(f"claim module {module.__file__} must define NUMBER, check(sources) and blocks(claim); "
                            f"it lacks {', '.join(missing)}")
        if not isinstance(module.NUMBER, int) or isinstance(module.NUMBER, bool):
            raise TypeError(f"claim module {module.__file__}: NUMBER must be an int, got {module.NUMBER!r}")
        found.append(module)
    by_number = {}
    for module in found:
        if module.NUMBER in by_number:
            raise ValueError(f"claim modules {by_number[module.NUMBER].__name__} and {module.__name__} share "
                             f"NUMBER = {module.NUMBER}; each claim needs its own row")
        by_number[module.NUMBER] = module
    return tuple(by_number[n] for n in sorted(by_number))


def claim_module(number: int) -> ModuleType:
    """The claim module whose ``NUMBER`` is ``number``."""
    for module in claim_modules():
        if module.NUMBER == number:
            return module
    raise KeyError(f"no claim module has NUMBER = {number}; claims: "
                   f"{', '.join(f'{m.NUMBER} ({m.__name__})' for m in claim_modules())}")


def all_claims(sources) -> list:
    """Every claim checked against ``sources`` (:class:`reports.verdicts.ClaimSources`), in ``NUMBER`` order.

    Raises
    ------
    ValueError
        A module's ``check`` returned a claim numbered otherwise than its ``NUMBER``.
    """
    claims = []
    for module in claim_modules():
        claim = module.check(sources)
        if claim.number != module.NUMBER:
            raise ValueError(f"{module.__name__}.check returned claim {claim.number}; its NUMBER is {module.NUMBER}")
        claims.append(claim)
    return claims
