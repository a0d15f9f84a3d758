"""Which takes train: the training-pair rule, the spread order of the training-size axis, and the
held-out kinds they leave, on hand-made numbers and on the shared Bandai takes' measured styles.

The pair rule is checked against an independent reference (every cross-style pair sorted once by
span, accepted when both styles are still free); on the shared takes the numbers come from
:func:`experiments.mocap_styles.style_table`, i.e. from the takes' measured right-hand heights.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from experiments.data import load_dataset
from experiments.data_label import data_label, short_take_names
from experiments.errors import ConfigError
from experiments.selection import spread_order, training_pairs
from tests.test_experiments import container

SHARED = "bandai_dataset1_walk"


def reference_pairs(names, labels, values, min_span):
    """Every pair of takes of different styles, sorted by (-span, names), accepted while both styles are free."""
    order = sorted(range(len(names)), key=lambda i: (values[i], names[i]))
    cands = []
    for a, b in itertools.combinations(order, 2):        # a before b in (value, name) order
        if labels[a] != labels[b]:
            cands.append((-(values[b] - values[a]), names[a], names[b], a, b))
    used, out = set(), []
    for neg, _, _, a, b in sorted(cands):
        if -neg < min_span:
            break
        if labels[a] in used or labels[b] in used:
            continue
        used.update((labels[a], labels[b]))
        out.append((names[a], names[b]))
    return out


# -- the pair rule on hand-made numbers ------------------------------------------------------------------

def test_pairs_are_widest_first_of_distinct_styles_without_reuse():
    names = ["a1", "a2", "b1", "b2", "c1", "c2", "d1"]
    labels = ["a", "a", "b", "b", "c", "c", "d"]
    values = [0.0, 0.9, 1.0, 0.2, 0.5, 0.45, 0.7]
    pairs = training_pairs(names, labels, values, min_span=0.1)
    # widest cross-style span: a1 (0.0) to b1 (1.0); then among c, d: c2 (0.45) to d1 (0.7)
    assert [(p.low, p.high) for p in pairs] == [("a1", "b1"), ("c2", "d1")]
    assert [p.span for p in pairs] == pytest.approx([1.0, 0.25])
    assert pairs[0].styles == ("a", "b")
    # a minimum span above the second pair's 0.25 leaves only the first
    assert len(training_pairs(names, labels, values, min_span=0.3)) == 1
    # the widest pair of the same style (a1..a2 = 0.9 < 1.0 here) is never drawn
    assert training_pairs(["x1", "x2"], ["x", "x"], [0.0, 5.0], 0.0) == []


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 5), st.integers(-50, 50)), min_size=2, max_size=14),
       st.integers(0, 30))
def test_pair_rule_matches_the_reference(takes, min_span):
    names = [f"t{i:02d}" for i in range(len(takes))]
    labels = [f"s{s}" for s, _ in takes]
    values = [float(v) for _, v in takes]
    got = [(p.low, p.high) for p in training_pairs(names, labels, values, float(min_span))]
    assert got == reference_pairs(names, labels, values, float(min_span))


def test_spread_order_prefixes_reach_both_ends_then_fill_gaps():
    assert spread_order([5.0, 1.0, 3.0, 2.0, 4.0]) == [1, 0, 2, 3, 4]      # ranks 0, 4, 2, 1, 3
    values = np.random.default_rng(0).normal(size=29)
    order = spread_order(values)
    assert sorted(order) == list(range(29))
    ranks = np.argsort(np.argsort(values))
    # the ends, then breadth first the middle of each gap: 14; 7, 21; 3, 10, 17, 24
    assert [int(ranks[i]) for i in order[:9]] == [0, 28, 14, 7, 21, 3, 10, 17, 24]


def test_short_names_and_data_labels():
    names = ["dataset-1_walk_active_001.bvh", "dataset-1_walk_angry_002.bvh"]
    assert short_take_names(names) == {names[0]: "active_001", names[1]: "angry_002"}   # prefix cut at "_"
    assert short_take_names(["walk.bvh", "walk_b.bvh"]) == {"walk.bvh": "walk", "walk_b.bvh": "walk_b"}
    assert data_label("walker") == "walker"
    assert data_label("bvh", "bandai_dataset1_walk", None) == "bandai_dataset1_walk"
    assert data_label("bvh", "bandai_dataset1_walk", "/data/my takes/") == "my takes"   # a folder wins


# -- experiment names follow the data set ----------------------------------------------------------------

@pytest.mark.parametrize("overrides, experiment", [
    ([], "walker"),
    (["experiment=paper"], "walker"),                             # the paper preset names no experiment
    (["experiment=paper", "data=bandai1"], SHARED),
    (["data=bandai2"], "bandai_dataset2_walk"),
    (["data=bvh", "data.folder=/somewhere/my_walks"], "my_walks"),
    (["tracking=server", "data=bandai1"], SHARED),
    (["experiment=real_pairs"], SHARED),
    (["experiment=main"], "walker"),
    (["experiment=training_size"], SHARED),
    (["experiment=ablation"], "ablation"),                        # a preset that names one keeps it
    (["experiment=paper", "data=bandai1", "tracking.experiment=mine"], "mine"),   # so does the user
])
def test_tracking_experiment_follows_the_data_set(overrides, experiment):
    assert container(overrides)["tracking"]["experiment"] == experiment


def test_presets_expand_to_the_documented_grids():
    from experiments.callbacks import expand_sweep
    from tests.test_experiments import composed

    jobs = expand_sweep(composed(["experiment=real_pairs"], hydra=True))
    assert len(jobs) == 3 * 2 * 5 * 5          # seeds x synthesis x the structures the claims read x pairs
    assert {j[1] for j in jobs} == {"synthesis=keypose", "synthesis=mlpg_planted"}
    # seeds outermost, pairs innermost: a sweep stopped early has every pair at the seeds it reached
    assert [j[0] for j in jobs[:50]] == ["hmm.seed=0"] * 50 and [j[3] for j in jobs[:5]] == [
        f"data.pair={p}" for p in range(5)]
    planted = container(["experiment=real_pairs", "synthesis=mlpg_planted"])["synthesis"]
    assert (planted["method"], planted["planted_feet"]) == ("mlpg", True)
    assert container(["experiment=real_pairs", "synthesis=keypose"])["synthesis"]["method"] == "keypose"
    jobs = expand_sweep(composed(["experiment=main"], hydra=True))
    assert len(jobs) == 6 * 2 * 3
    assert container(["experiment=main"])["data"]["kind"] == "walker"
    jobs = expand_sweep(composed(["experiment=training_size"], hydra=True))
    assert len(jobs) == 6 * 4 * 2 * 2
    assert {j[0] for j in jobs} >= {"data.n_train_takes=1", "data.n_train_takes=null"}
    assert {j[2] for j in jobs} == {"hmm.n_states=1", "hmm.n_states=4"}


# -- on the shared takes ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def shared_table(mocap_dir):
    from experiments.mocap_styles import style_table

    df = style_table(mocap_dir / SHARED).set_index("file")
    df["label"] = df.index.str.extract(r"^dataset-1_walk_(.+)_\d+\.bvh$", expand=False)
    return df


def pair_data(mocap_dir, *overrides):
    return container(["data=bvh", f"data.folder={mocap_dir / SHARED}", "data.select=pair", *overrides])["data"]


@pytest.mark.shared_data
def test_shared_takes_give_at_least_five_pairs_by_measured_hand_height(mocap_dir, shared_table):
    df = shared_table
    usable = df[df["frames"] >= 60]
    counts = usable["label"].value_counts()
    cands = usable[usable["label"].map(counts) >= 2]            # a second take for the within-style held-out
    assert "normal" not in set(cands["label"])                   # normal_002 has 31 frames
    pairs = training_pairs(cands.index, cands["label"], cands["hand_height_right"], 0.05)
    assert len(pairs) >= 5
    assert all(p.low_style != p.high_style and p.span >= 0.05 for p in pairs)
    styles = [s for p in pairs for s in p.styles]
    assert len(styles) == len(set(styles))                       # no style in two pairs
    assert [p.span for p in pairs] == sorted((p.span for p in pairs), reverse=True)
    # pair 0 spans the candidates' whole measured range (its two ends are of different styles)
    lo, hi = cands["hand_height_right"].idxmin(), cands["hand_height_right"].idxmax()
    assert (pairs[0].low, pairs[0].high) == (lo, hi)
    assert pairs[0].span == pytest.approx(cands["hand_height_right"].max() - cands["hand_height_right"].min())

    for k, pair in enumerate(pairs):
        data = load_dataset(pair_data(mocap_dir, f"data.pair={k}"))
        assert [t.name for t in data.train] == [pair.low, pair.high]
        assert [t.theta[0] for t in data.train] == [0.0, 1.0]
        within = {t.name for t in data.heldout if t.heldout_kind == "within_style"}
        other = {t.name for t in data.heldout if t.heldout_kind == "other_style"}
        # within style: the other take of each training style; other styles: every remaining usable take
        assert within == set(usable.index[usable["label"].isin(pair.styles)]) - {pair.low, pair.high}
        assert len(within) == 2
        assert other == set(usable.index[~usable["label"].isin(pair.styles)])
        held = {t.name: t for t in data.heldout}
        for name in within | other:      # theta = measured value on the pair's 0..1 scale
            v = df.loc[name, "hand_height_right"]
            assert held[name].theta[0] == pytest.approx((v - pair.low_value) / pair.span)
        p = data.run_params()
        short = [n.removeprefix("dataset-1_walk_").removesuffix(".bvh") for n in (pair.low, pair.high)]
        assert p["data.pair_label"] == "+".join(short)
        assert p["data.label"] == SHARED and p["data.pair_span"] == pytest.approx(pair.span)
        assert p["data.n_heldout.within_style"] == 2 and p["data.n_heldout.other_style"] == len(other)


#: The pairs the rule draws on the shared takes (hand_height_right, min span 5 cm), with their spans in
#: cm and within-style held-out takes, as listed in docs/experiments.md ("Training pairs"): the numbers the
#: real_pairs and dtg_generalisation presets sweep over, pinned so a change to the rule, the measure or the
#: take filter shows up here.
SHARED_PAIRS = [("tired_002+musical_002", 42.75, {"musical_001", "tired_001"}),
                ("not-confident_002+proud_002", 27.52, {"not-confident_001", "proud_001"}),
                ("sad_002+happy_002", 22.80, {"happy_001", "sad_001"}),
                ("old_001+childish_002", 19.12, {"childish_001", "old_002"}),
                ("masculinity_001+angry_001", 12.51, {"angry_002", "masculinity_002"}),
                ("feminine_001+chimpira_002", 6.09, {"chimpira_001", "feminine_002"})]


@pytest.mark.shared_data
def test_shared_pairs_are_the_documented_six(mocap_dir):
    for k, (label, span_cm, within) in enumerate(SHARED_PAIRS):
        data = load_dataset(pair_data(mocap_dir, f"data.pair={k}"))
        p = data.run_params()
        assert p["data.pair_label"] == label
        assert 100 * p["data.pair_span"] == pytest.approx(span_cm, abs=0.01)
        assert {data.short_names[t.name] for t in data.heldout if t.heldout_kind == "within_style"} == within
        # 29 usable takes of 15 styles: 2 train, 2 held out within style, the other 25 of 13 other styles
        assert (p["data.n_train"], p["data.n_heldout.within_style"], p["data.n_heldout.other_style"]) == (2, 2, 25)
    with pytest.raises(ConfigError, match=r"^data\.pair = 6: expected an index 0\.\.5 of the 6 training pairs"):
        load_dataset(pair_data(mocap_dir, "data.pair=6"))


@pytest.mark.shared_data
def test_other_style_subset_and_pair_errors_on_the_shared_takes(mocap_dir, shared_table):
    full = load_dataset(pair_data(mocap_dir, "data.pair=1"))
    others = [t for t in full.heldout if t.heldout_kind == "other_style"]
    sub = load_dataset(pair_data(mocap_dir, "data.pair=1", "data.other_style_heldout=4"))
    picked = [t for t in sub.heldout if t.heldout_kind == "other_style"]
    assert len(picked) == 4
    values = [t.measured for t in others]
    assert min(t.measured for t in picked) == min(values) and max(t.measured for t in picked) == max(values)

    with pytest.raises(ConfigError) as err:
        load_dataset(pair_data(mocap_dir, "data.pair=99"))
    msg = str(err.value)
    assert err.value.key == "data.pair" and "\n" not in msg
    assert "data.min_pair_span = 0.05 m" in msg and "span 42.7 cm" in msg      # 33.1 cm - (-9.6 cm), units named
    assert msg.count(", span ") == int(msg.split(" of the ")[1].split()[0])       # every pair listed
    with pytest.raises(ConfigError, match=r"^data\.min_pair_span = 1\.0: no two takes"):
        load_dataset(pair_data(mocap_dir, "data.min_pair_span=1.0"))
    with pytest.raises(ConfigError, match=r"^data\.holdout = sad: select=pair chooses"):
        load_dataset(pair_data(mocap_dir, "data.holdout=sad"))


@pytest.mark.shared_data
def test_training_size_takes_are_nested_and_keep_their_theta(mocap_dir, shared_table):
    base = ["data=bvh", f"data.folder={mocap_dir / SHARED}", "data.select=all"]
    every = load_dataset(container(base)["data"])
    assert len(every.train) == 29 and every.heldout == []
    theta = {t.name: t.theta[0] for t in every.train}
    previous = set()
    for k in (1, 2, 4, 8, 16, 29):
        data = load_dataset(container([*base, f"data.n_train_takes={k}"])["data"])
        names = {t.name for t in data.train}
        assert len(names) == k and names >= previous                # a smaller set is a subset of a larger
        assert all(t.theta[0] == theta[t.name] for t in data.train)   # scaled over every candidate
        previous = names
    h = shared_table.loc[shared_table["frames"] >= 60, "hand_height_right"]
    two = load_dataset(container([*base, "data.n_train_takes=2"])["data"])
    assert {t.name for t in two.train} == {h.idxmin(), h.idxmax()}
    with pytest.raises(ConfigError, match=r"^data\.n_train_takes = 30: only 29 candidate takes"):
        load_dataset(container([*base, "data.n_train_takes=30"])["data"])
    with pytest.raises(ConfigError, match=r"^data\.n_train_takes = 3: .*expected data\.select=all"):
        load_dataset(container([*base[:-1], "data.n_train_takes=3"])["data"])


@pytest.mark.shared_data
def test_heldout_files_get_their_kind_from_the_training_labels(mocap_dir):
    held = ["dataset-1_walk_musical_001.bvh", "dataset-1_walk_happy_001.bvh"]
    data = load_dataset(container(["data=bvh", f"data.folder={mocap_dir / SHARED}",
                                   f"data.heldout_files=[{','.join(held)}]"])["data"])
    assert [t.name for t in data.train] == ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh"]
    assert [t.heldout_kind for t in data.heldout] == ["within_style", "other_style"]   # musical trains
    p = data.run_params()       # the default farthest pair is a pair too: its label for run names
    assert p["data.pair_label"] == "normal_001+musical_002"
    assert p["data.pair_span"] == pytest.approx(data.train[1].measured - data.train[0].measured)
    assert p["data.heldout.0.kind"] == "within_style" and p["data.label"] == SHARED
