"""Initial labels of a StyleHMM fit (sdtg.model.init) against known ground truth."""
from __future__ import annotations

import numpy as np
import pytest

from sdtg.model.init import enforce_min_size, initial_labels, kmeans, phase_states, subarcs


def test_kmeans_recovers_well_separated_clusters():
    rng = np.random.default_rng(0)
    centres = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    truth = np.repeat([0, 1, 2], [30, 20, 10])
    X = centres[truth] + 0.1 * rng.normal(size=(60, 2))
    labels = kmeans(X, 3, np.random.default_rng(1))
    # the same partition up to a relabelling
    pairs = {(int(a), int(b)) for a, b in zip(truth, labels)}
    assert len(pairs) == 3 and len({b for _, b in pairs}) == 3


def test_enforce_min_size_moves_the_nearest_points():
    dist = np.array([[0.0, 5.0], [0.0, 1.0], [0.0, 3.0], [0.0, 2.0], [0.0, 4.0], [9.0, 0.0]])
    labels = enforce_min_size(np.array([0, 0, 0, 0, 0, 1]), dist, 2, 3)
    # cluster 1 needs two more: the points nearest to it are 1 (distance 1) and 3 (distance 2)
    assert labels.tolist() == [0, 1, 0, 1, 0, 1]


def test_phase_states_cut_a_loop_into_equal_arcs():
    # 40 points on a circle in the plane of largest spread: four arcs of ten points each
    angle = (np.arange(40) + 0.5) * 2 * np.pi / 40
    X = np.column_stack([3 * np.cos(angle), 3 * np.sin(angle), 0.01 * np.cos(3 * angle)])
    states = phase_states(X, 4)
    assert np.bincount(states).tolist() == [10, 10, 10, 10]
    # consecutive points share a state: exactly four changes of label around the loop
    assert int(np.sum(states != np.roll(states, 1))) == 4


def test_subarcs_split_a_state_in_arc_order():
    comps = subarcs(np.array([7, 7, 8, 8, 9, 9]), 2)
    assert comps.tolist() == [0, 0, 0, 0, 1, 1]
    assert subarcs(np.array([5, 5, 5, 5]), 2).tolist() == [0, 0, 1, 1]   # one arc, two components


def test_uniform_labels_cut_each_sequence_into_equal_segments():
    X = np.random.default_rng(2).normal(size=(12, 3))
    omega = np.ones((12, 1))
    states, comps = initial_labels(X, omega, np.array([8, 4]), 2, 1, "uniform", np.random.default_rng(0))
    assert states.tolist() == [0] * 4 + [1] * 4 + [0] * 2 + [1] * 2
    assert comps.tolist() == [0] * 12
    with pytest.raises(ValueError, match="init='uniform' gives state"):
        initial_labels(X, omega, np.array([8, 4]), 2, 7, "uniform", np.random.default_rng(0))
