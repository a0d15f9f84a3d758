"""The claims package's contract: a claim is one module ``reports/claims/claim_<name>.py`` (``NUMBER``,
``check``, ``blocks``), found by the package itself, so adding a claim is adding one file.

Checked by dropping a sixth claim module beside the five (on the package's search path) and
building the Claims section of a hand-made sweep: its row, its subsection and the table's
caption follow; broken modules are refused with the file named.
"""
from __future__ import annotations

import sys
import textwrap

import pandas as pd
import pytest

import reports.claims
from reports.claims import all_claims, claim_modules
from reports.collect import SweepData, derive
from reports.verdicts import ClaimSources

SIXTH = '''
from reports.tables import claim_subsection
from reports.verdicts import SUPPORTED, Claim

NUMBER = {number}


def check(sources):
    n = len(sources.data.runs)
    return Claim(NUMBER, "A sixth claim.", "always supported", SUPPORTED, f"{{n}} runs read",
                 evidence=[("runs", str(n))])


def blocks(claim):
    return claim_subsection(claim)
'''


def _data() -> SweepData:
    rows = [{"run_id": f"r{i}", "status": "FINISHED", "start_time": pd.Timestamp("2026-01-01", tz="UTC"),
             "params.structure.name": "dtg", "params.hmm.n_states": "4", "params.hmm.n_mix": "2",
             "params.hmm.seed": str(i), "params.data.holdout": "null", "tags.sdtg.outcome": "ok",
             "metrics.fit_failed": 0.0, "metrics.n_features": 100.0, "metrics.n_train_frames": 400.0}
            for i in range(3)]
    df = derive(pd.DataFrame(rows))
    return SweepData("sqlite://", "1", "test", None, df, df.iloc[0:0],
                     pd.DataFrame(columns=["run_id", "key", "step", "value"]))


@pytest.fixture
def extra_claims(tmp_path, monkeypatch):
    """A folder on the claims package's search path: write ``claim_*.py`` files into it."""
    monkeypatch.setattr(reports.claims, "__path__", [*reports.claims.__path__, str(tmp_path)])
    claim_modules.cache_clear()
    yield tmp_path
    claim_modules.cache_clear()
    for name in [m for m in sys.modules if m.startswith("reports.claims.claim_") and "extra" in m]:
        del sys.modules[name]


def test_the_five_claims_are_one_module_each_in_the_papers_order():
    modules = claim_modules()
    assert [m.NUMBER for m in modules] == [1, 2, 3, 4, 5]
    assert [m.__name__.rsplit(".", 1)[1] for m in modules] == [
        "claim_full_singular", "claim_dtg_learns", "claim_pca_tradeoff", "claim_linear_interpolation",
        "claim_float64"]
    claims = all_claims(ClaimSources(_data(), float64_checks=[]))
    assert [c.number for c in claims] == [1, 2, 3, 4, 5]


def test_adding_a_claim_is_adding_one_file(extra_claims):
    from reports.assembly import ReportBuilder
    from reports.document import Heading, Table
    from reports.sections.claims import claims_section

    (extra_claims / "claim_extra_sixth.py").write_text(textwrap.dedent(SIXTH.format(number=6)))
    builder = ReportBuilder(_data(), "now", float64_checks=[])
    assert [c.number for c in builder.claims] == [1, 2, 3, 4, 5, 6]
    assert builder.claims[-1].reason == "3 runs read"          # checked against the sweep's 3 runs
    section = claims_section(builder)
    (table,) = [b for b in section.blocks if isinstance(b, Table) and b.id == "claims-table"]
    assert table.caption == "The six claims"
    assert [r[0].text for r in table.rows] == ["1", "2", "3", "4", "5", "6"]
    assert table.rows[-1][2].text == "supported"
    headings = [b.id for b in section.blocks if isinstance(b, Heading)]
    assert "claim-6" in headings and headings.index("claim-6") > headings.index("claim-5")
    evidence = [b for b in section.blocks if isinstance(b, Table) and b.id == "claim-6-evidence"]
    assert [[c.text for c in row] for row in evidence[0].rows] == [["runs", "3"]]


def test_a_claim_placed_by_its_number_not_its_file_name(extra_claims):
    (extra_claims / "claim_extra_aaa_first.py").write_text(textwrap.dedent(SIXTH.format(number=0)))
    assert [m.NUMBER for m in claim_modules()] == [0, 1, 2, 3, 4, 5]


def test_two_claims_with_one_number_are_refused(extra_claims):
    (extra_claims / "claim_extra_twin.py").write_text(textwrap.dedent(SIXTH.format(number=3)))
    with pytest.raises(ValueError, match=r"claim_extra_twin and reports\.claims\.claim_pca_tradeoff share NUMBER = 3"):
        claim_modules()


def test_a_claim_module_without_blocks_is_refused_naming_its_file(extra_claims):
    path = extra_claims / "claim_extra_broken.py"
    path.write_text("NUMBER = 7\n\ndef check(sources):\n    return None\n")
    with pytest.raises(TypeError, match=f"{path}.*lacks blocks"):
        claim_modules()
