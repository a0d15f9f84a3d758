"""Style labels from file names (with a fallback for folders the pattern does not fit) and the style-gap message."""
from __future__ import annotations

import logging
import re

import pytest

from experiments.data import load_dataset
from experiments.errors import ConfigError
from experiments.take_labels import fallback_label, shared_prefix, take_labels

DEFAULT = re.compile(r"^dataset-1_walk_(?P<label>.+)_\d+\.bvh$")


def test_another_data_sets_names_fall_back_to_the_style_between_prefix_and_take_number():
    names = ["dataset-2_walk_normal_001.bvh", "dataset-2_walk_not-confident_002.bvh", "dataset-2_walk_happy_001.bvh",
             "dataset-1_walk_sad_002.bvh"]
    labels, fallback = take_labels(names, DEFAULT)
    assert labels == {"dataset-2_walk_normal_001.bvh": "normal", "dataset-2_walk_not-confident_002.bvh": "not-confident",
                      "dataset-2_walk_happy_001.bvh": "happy", "dataset-1_walk_sad_002.bvh": "sad"}
    assert fallback == names[:3]


def test_the_shared_prefix_is_cut_at_a_separator():
    # "dataset-2_walk_n" is what the names share; the label must keep its "n"
    assert shared_prefix(["dataset-2_walk_normal_001.bvh", "dataset-2_walk_not-confident_001.bvh"]) == "dataset-2_walk_"
    assert shared_prefix(["a.bvh"]) == ""
    assert fallback_label("take 12.bvh") == "take"
    assert fallback_label("jog-3.bvh", "jog-") == "jog"           # nothing but the number left: the stem's label
    assert fallback_label("007.bvh") == "007"


@pytest.fixture(scope="module")
def other_folder(tmp_path_factory):
    """Walker takes under names the default pattern does not match; two close in hand height."""
    from sdtg.motion import write_bvh
    from sdtg.motion.walker import generate_walk

    folder = tmp_path_factory.mktemp("other")
    for name, raise_ in (("lab-B_stiff_01.bvh", 0.0), ("lab-B_loose_01.bvh", 1.0), ("lab-B_loose_02.bvh", 0.9),
                         ("lab-B_stiff_02.bvh", 0.02)):
        write_bvh(generate_walk({"arm_raise": raise_}, n_frames=70, seed=1), folder / name)
    return folder


def bvh(folder, **kw):
    from omegaconf import OmegaConf

    from experiments.paths import CONF_DIR

    cfg = OmegaConf.to_container(OmegaConf.load(CONF_DIR / "data" / "bvh.yaml"))
    cfg.update(folder=str(folder), **kw)
    return cfg


def test_names_the_pattern_misses_among_names_it_matches_get_labels_and_a_warning(other_folder, caplog):
    # the pattern reads the stiff takes; the loose ones fall back to the name between prefix and number
    pattern = r"^lab-B_(?P<label>stiff)_\d+\.bvh$"
    with caplog.at_level(logging.WARNING, logger="experiments.data"):
        data = load_dataset(bvh(other_folder, select="all", holdout="loose", min_style_gap=0.0, label_pattern=pattern))
    assert sorted(t.name for t in data.heldout) == ["lab-B_loose_01.bvh", "lab-B_loose_02.bvh"]
    assert {t.label for t in data.train} == {"stiff"}
    (msg,) = [r.getMessage() for r in caplog.records if "data.label_pattern" in r.getMessage()]
    assert "matches 2 of 4 file names" in msg and "lab-B_loose_01.bvh -> loose" in msg


def test_the_style_gap_message_has_units_and_names_the_keys_to_set(other_folder):
    from sdtg.motion.styles import hand_height
    from sdtg.motion import read_bvh

    files = ["lab-B_stiff_01.bvh", "lab-B_stiff_02.bvh"]
    with pytest.raises(ConfigError) as err:
        load_dataset(bvh(other_folder, files=files, select="all"))
    text = str(err.value)
    span = abs(hand_height(read_bvh(other_folder / files[1])) - hand_height(read_bvh(other_folder / files[0])))
    assert span < 0.05
    assert err.value.key == "data.files" and "\n" not in text
    assert f"spans {span:.3g} m ({100 * span:.3g} cm), less than data.min_style_gap = 0.05 m" in text
    for key in ("data.styles", "data.style_measure", "data.min_style_gap (in m)", "experiments.mocap_styles"):
        assert key in text


def test_every_style_measure_has_a_unit():
    from sdtg.motion.styles import MEASURE_UNITS, STYLE_MEASURES, measure_unit

    assert set(MEASURE_UNITS) == set(STYLE_MEASURES)
    assert measure_unit("speed") == "m/s" and measure_unit("cadence") == "steps/min"
    with pytest.raises(KeyError, match="unknown"):
        measure_unit("bogus")


def test_a_prefix_that_would_eat_the_label_is_cut_back():
    labels, _ = take_labels(["lab-B_loose_01.bvh", "lab-B_loose_02.bvh"], re.compile("^$"))
    assert set(labels.values()) == {"loose"}
