"""Crafted model files (issue 22 items 7-8): refused with a ModelFileError naming the file and the
field, before anything the json does not describe is allocated (peak traced memory < 100 MB,
measured with tracemalloc around the load), and junction trees that do not add up are refused.

Every file here carries correct digests (a forger recomputes them: they prove integrity, not
origin), so only the content checks stand between it and the loader.  How long each refusal
takes is measured by ``benchmarks/bench_model_files.py``.
"""
from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from support.crafted_models import (arrays_of, bomb, forged_separators, overlapping, refusal, rehash,
                                    small_model, write_npz)

from sdtg.model import ModelFileError
from sdtg.structure import StructuredGaussian

#: The issue's budget for refusing a crafted file.
PEAK_MB = 100


@pytest.fixture(scope="module")
def model():
    m = small_model()
    assert any(len(g.separators) for row in m.covariances_ for g in row)   # there are separators to forge
    return m


@pytest.fixture
def saved(model, tmp_path):
    npz, js = model.save(tmp_path / "m")
    return npz, js


def _refused(path, field, match):
    error, peak = refusal(path)
    assert isinstance(error, ModelFileError), f"{type(error).__name__}: {error}"
    assert error.field == field, error
    assert error.path.name in str(error)
    assert re.search(match, str(error)), str(error)
    assert peak < PEAK_MB, f"refusing it took {peak:.0f} MB"
    return error


def _edit_member(npz, js, name, value):
    arrays = arrays_of(npz)
    arrays[name] = value
    write_npz(npz, arrays)
    rehash(npz, js)


def _edit_json(js, npz, edit):
    meta = json.loads(js.read_text())
    edit(meta)
    rehash(npz, js, meta)


# ----------------------------------------------------------------------------- sizes before allocation
@pytest.mark.parametrize("dim", [6000, 10 ** 6])
def test_covariance_dim_must_be_the_models_before_anything_is_built(saved, dim):
    npz, js = saved
    _edit_member(npz, js, "cov_0_1__dim", np.array(dim))
    _refused(npz, "cov_0_1__dim", rf"m\.npz: cov_0_1__dim: covariance of state 0, component 1: "
                                   rf"covariance has dimension {dim}, expected 5 \(shapes\.n_features\)")


def test_a_compressed_member_is_refused_before_it_is_decompressed(saved):
    """985 kB of deflate that would decompress to 1 GB, in place of a listed member."""
    npz, js = saved
    members = arrays_of(npz)
    del members["cov_1_0__clique_values"]
    write_npz(npz, members, deflated={"cov_1_0__clique_values": bomb()})
    assert npz.stat().st_size < 2 * 2 ** 20 and bomb()[2] > 2 ** 30
    rehash(npz, js)
    _refused(npz, "cov_1_0__clique_values", r"member 'cov_1_0__clique_values\.npy' is compressed")


def test_a_member_the_json_does_not_list_is_refused_unread(saved):
    npz, js = saved
    members = arrays_of(npz)
    write_npz(npz, members, deflated={"payload": bomb()})    # the 985 kB -> 1 GB member
    rehash(npz, js)
    _refused(npz, "payload.npy", r"holds member 'payload\.npy', which the json does not list")
    members["payload"] = np.zeros(3)                         # small and stored: still not listed
    write_npz(npz, members)
    rehash(npz, js)
    _refused(npz, "payload.npy", r"holds member 'payload\.npy', which the json does not list")


def test_a_header_that_disagrees_with_its_size_is_refused(saved):
    """A stored member whose npy header gives the predicted shape but whose entry holds 16 bytes."""
    npz, js = saved
    members = arrays_of(npz)
    header = np.lib.format.header_data_from_array_1_0(np.zeros(1))
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {**header, "shape": (5, 5)})   # the shape json predicts
    members["cov_0_0__precision"] = buf.getvalue() + bytes(16)                # but only 2 of 25 values
    write_npz(npz, members)
    rehash(npz, js)
    _refused(npz, "cov_0_0__precision", r"member 'cov_0_0__precision\.npy' declares \d+ bytes; its npy "
                                        r"header says \d+ \+ 200")


def test_overlapping_members_are_refused(saved):
    """One directory entry stretched over the next member: the same bytes read twice."""
    npz, js = saved
    assert overlapping(npz, "cov_0_0__clique_index") == "cov_0_0__clique_values"
    rehash(npz, js)
    _refused(npz, "cov_0_0__clique_index", r"member 'cov_0_0__clique_index\.npy' .* overlaps the next "
                                           r"member")


def test_a_json_larger_or_more_nested_than_a_model_is_refused_before_parsing(saved):
    npz, js = saved
    meta = json.loads(js.read_text())
    js.write_text(json.dumps(meta, indent=1) + " " * (5 * 2 ** 20))          # whitespace: same digest
    _refused(js, "", r"m\.json: is \d+ bytes; a model description is at most 4194304 bytes")
    meta["history"] = [{} for _ in range(200_000)]
    rehash(npz, js, meta)
    _refused(js, "", r"has 2000\d\d '\[' or '\{' characters")


# ----------------------------------------------------------------------------- every json field typed
@pytest.mark.parametrize("edit, field, match", [
    (lambda m: m["history"].insert(1, 3.5), "history[1]",
     r"history\[1\]: expected an object \(one EM iteration's record\); found 3\.5"),
    (lambda m: m["history"][2].update(log_likelihood="high"), "history[2].log_likelihood",
     r"expected a number or null; found 'high'"),
    (lambda m: m["fitted"].update(style_scale="abc"), "fitted.style_scale",
     r"fitted\.style_scale: expected null or a list of 1 finite numbers .*; found 'abc'"),
    (lambda m: m["fitted"].update(style_min=[0.0, 1.0]), "fitted.style_min",
     r"expected null or a list of 1 finite numbers"),
    (lambda m: m["fitted"].update(converged="yes"), "fitted.converged",
     r"expected true or false; found 'yes'"),
    (lambda m: m["shapes"].update(n_states="2"), "shapes.n_states",
     r"expected an integer in \[1, 1024\]; found '2'"),
    (lambda m: m["shapes"].update(n_features=10 ** 6), "shapes.n_features",
     r"expected an integer in \[1, 10000\]; found 1000000"),
    (lambda m: m["hyperparameters"].update(tol="small"), "hyperparameters.tol",
     r"expected a number or null; found 'small'"),
    (lambda m: m["hyperparameters"].update(ridge=-1.0), "hyperparameters",
     r"not accepted by StyleHMM \(ValueError: ridge must be a finite number > 0; got -1\.0\)"),
    (lambda m: m["hyperparameters"].update(structure_options={"variance_floor": [1]}),
     "hyperparameters.structure_options", r"expected null or an object of numbers"),
    (lambda m: m.update(groups=[[0, 1], [1, 2, 3, 4]]), "groups",
     r"expected vertex groups that partition the 5 feature dimensions exactly once"),
    (lambda m: m.update(extra={"a": 1}), "extra", r"entry 'extra' is not part of format version 2"),
    (lambda m: m["arrays"].append("cov_0_0__basis_of_evil"), "arrays",
     r"lists array 'cov_0_0__basis_of_evil', which a 'dtg' model of 2 states x 2 components does not have"),
])
def test_every_json_field_is_checked_by_type_and_bound(saved, edit, field, match):
    npz, js = saved
    _edit_json(js, npz, edit)
    error = _refused(js, field, r"m\.json: (.*: )?" + match)
    assert error.path == js


# ----------------------------------------------------------------------------- junction trees
@pytest.mark.parametrize("scale", [1.2, 2.0])
def test_scaled_separators_are_refused(model, saved, scale):
    npz, js = saved
    prefix, parts = forged_separators(model, sep_scale=scale)
    forged = StructuredGaussian.from_arrays("dtg", parts)
    # the forgery is self-consistent under the block formulas, which is all the old loader checked
    np.testing.assert_allclose(forged.precision_, parts["precision"], rtol=1e-12)
    assert np.linalg.eigvalsh(forged.precision_)[0] > 0
    arrays = arrays_of(npz)
    arrays.update({prefix + k: v for k, v in parts.items()})
    write_npz(npz, arrays)
    rehash(npz, js)
    _refused(npz, prefix + "sep_values", r"covariance of state \d, component \d: a separator covariance "
                                         r"is not the sub-block of its cliques .*the junction tree is "
                                         r"inconsistent")


def test_a_tree_missing_a_separator_is_refused_by_its_log_determinant(model, saved):
    """Consistent blocks but one separator dropped: the block formula's log-determinant is then
    not that of the precision it builds."""
    npz, js = saved
    prefix, parts = forged_separators(model, drop_last=True)
    sign, logdet_k = np.linalg.slogdet(parts["precision"])
    assert sign > 0 and abs(float(parts["logdet"]) + logdet_k) > 0.01      # the lie is a real one
    arrays = arrays_of(npz)
    arrays.update({prefix + k: v for k, v in parts.items()})
    write_npz(npz, arrays)
    rehash(npz, js)
    _refused(npz, prefix + "logdet", r"stored log-determinant .* is not that of the stored precision")

