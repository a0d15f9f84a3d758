"""The figures' choice of a run's synthesis by theta (experiments.long_walks_figures)."""
import pytest

from experiments.long_walks_figures import _synth_file


def test_a_theta_is_matched_by_value_and_a_missing_one_names_what_the_run_has(tmp_path):
    synth = tmp_path / "synth"
    synth.mkdir()
    for t in ("0", "0.25", "1"):
        (synth / f"theta_{t}.bvh").write_text("")
    assert _synth_file(tmp_path, "1.0") == synth / "theta_1.bvh"
    assert _synth_file(tmp_path, "0.250") == synth / "theta_0.25.bvh"
    with pytest.raises(SystemExit, match=r"--theta 0.5: .*the run has: 0, 0.25, 1"):
        _synth_file(tmp_path, "0.5")
