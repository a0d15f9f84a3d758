"""Model files as an attacker writes them: any arrays, any members, any json, digests recomputed.

Shared by ``tests/test_model_files.py`` (each file refused, with the field and within 100 MB)
and ``benchmarks/bench_model_files.py`` (how long and how much memory each refusal takes).
A careful forger recomputes both SHA-256 digests, so every file here passes them: only the
content checks can refuse it.
"""
from __future__ import annotations

import functools
import hashlib
import io
import json
import struct
import tracemalloc
import zipfile
import zlib
from pathlib import Path

import numpy as np

from sdtg.model import StyleHMM
from sdtg.model.file_schema import meta_digest

#: Uncompressed size of the decompression bomb (~1 GB of zeros in ~1 MB of deflate).
BOMB_BYTES = 2 ** 30


def small_model(structure="dtg", seed=3, D=5, T=150) -> StyleHMM:
    """A fitted two-state model with separators (DTG with a floor) on correlated styled data."""
    rng = np.random.default_rng(seed)
    L = rng.normal(size=(D, D)) / np.sqrt(D)
    seqs = []
    for s in (0.0, 0.5, 1.0):
        states = (np.arange(T) // 25) % 2
        seqs.append(4.0 * states[:, None] + s + rng.normal(size=(T, D)) @ L.T)
    return StyleHMM(n_states=2, n_mix=2, structure=structure, n_iter=4, tol=-np.inf, random_state=0,
                    structure_options={"variance_floor": 0.05}).fit(seqs, [0.0, 0.5, 1.0])


def arrays_of(npz: Path) -> dict:
    with np.load(npz, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def npy_bytes(array) -> bytes:
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asarray(array), allow_pickle=False)
    return buf.getvalue()


def write_npz(npz: Path, members: dict, deflated: dict | None = None) -> None:
    """An npz of ``members`` (name -> array, or bytes already in npy form), each stored, plus the
    ``deflated`` ones (name -> (crc, deflate data, uncompressed size)) compressed, written as raw
    zip records so that a huge member never exists uncompressed here."""
    out, central = bytearray(), bytearray()
    entries = [(name, zipfile.ZIP_STORED, *_stored(value)) for name, value in members.items()]
    entries += [(name, zipfile.ZIP_DEFLATED, *value) for name, value in (deflated or {}).items()]
    for name, method, crc, data, size in entries:
        n, offset = f"{name}.npy".encode(), len(out)
        out += struct.pack("<4sHHHHHIIIHH", b"PK\x03\x04", 20, 0, method, 0, 0x21, crc, len(data), size,
                           len(n), 0) + n + data
        central += struct.pack("<4sHHHHHHIIIHHHHHII", b"PK\x01\x02", 20, 20, 0, method, 0, 0x21, crc,
                               len(data), size, len(n), 0, 0, 0, 0, 0, offset) + n
    directory = len(out)
    out += central + struct.pack("<4sHHHHIIH", b"PK\x05\x06", 0, 0, len(entries), len(entries),
                                 len(central), directory, 0)
    npz.write_bytes(bytes(out))


def _stored(value):
    data = value if isinstance(value, bytes) else npy_bytes(value)
    return zlib.crc32(data), data, len(data)


def rehash(npz: Path, js: Path, meta: dict | None = None) -> dict:
    """Both digests recomputed for the npz as it is now (and ``meta`` if given)."""
    meta = json.loads(js.read_text()) if meta is None else meta
    meta["npz_sha256"] = hashlib.sha256(npz.read_bytes()).hexdigest()
    meta["sha256"] = meta_digest(meta)
    js.write_text(json.dumps(meta))
    return meta


@functools.lru_cache(maxsize=1)
def bomb(n_bytes: int = BOMB_BYTES):
    """(crc, deflate data, size) of an npy float64 vector of ``n_bytes`` zeros: ~1 MB for 1 GB.

    Deflate resets at every full flush, so each MB of zeros compresses to the same ~1 kB block
    and the stream is that block repeated: it is built without ever compressing 1 GB.
    """
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False,
                                                  "shape": (n_bytes // 8,)})
    header = header.getvalue()
    zeros = bytes(2 ** 20)
    c = zlib.compressobj(6, zlib.DEFLATED, -15)
    head = c.compress(header) + c.flush(zlib.Z_FULL_FLUSH)
    block = c.compress(zeros) + c.flush(zlib.Z_FULL_FLUSH)
    data = head + block * (n_bytes // len(zeros)) + c.flush()
    crc = zlib.crc32(header)
    for _ in range(n_bytes // len(zeros)):
        crc = zlib.crc32(zeros, crc)
    return crc, data, len(header) + n_bytes


def overlapping(npz: Path, first: str) -> str:
    """Stretch member ``first``'s directory entry over the member after it (the overlap zip bomb,
    stored); returns that member's name.

    The central directory's sizes and CRC of ``first`` are rewritten so that reading it returns
    its own bytes followed by the next member's local header and data: two entries, one stretch.
    """
    payload = bytearray(npz.read_bytes())
    with zipfile.ZipFile(io.BytesIO(bytes(payload))) as zf:
        a = zf.getinfo(f"{first}.npy")
        b = min((i for i in zf.infolist() if i.header_offset > a.header_offset),
                key=lambda i: i.header_offset)
        start_dir = zf.start_dir
    data_start = a.header_offset + 30 + struct.unpack("<HH", payload[a.header_offset + 26:
                                                                    a.header_offset + 30])[1] \
        + len(a.filename)
    name_len, extra_len = struct.unpack("<HH", payload[b.header_offset + 26:b.header_offset + 30])
    b_end = b.header_offset + 30 + name_len + extra_len + b.compress_size
    size = b_end - data_start
    crc = zlib.crc32(bytes(payload[data_start:b_end]))
    pos = start_dir
    while pos < len(payload) and payload[pos:pos + 4] == b"PK\x01\x02":
        n, e, c = struct.unpack("<HHH", payload[pos + 28:pos + 34])
        if payload[pos + 46:pos + 46 + n].decode() == a.filename:
            struct.pack_into("<III", payload, pos + 16, crc, size, size)
        pos += 46 + n + e + c
    npz.write_bytes(bytes(payload))
    return b.filename[:-4]


def refusal(path) -> tuple[Exception | None, float]:
    """(the exception ``load_model(path)`` raised or None, peak traced memory in MB)."""
    from sdtg.model import load_model
    tracemalloc.start()
    error = None
    try:
        load_model(path)
    except Exception as e:       # noqa: BLE001 -- the kind of exception is what is measured
        error = e
    finally:
        peak = tracemalloc.get_traced_memory()[1] / 2 ** 20
        tracemalloc.stop()
    return error, peak


def forged_separators(model, sep_scale=1.0, drop_last=False) -> tuple[str, dict]:
    """(prefix, arrays) of the first component with separators, its separators scaled (or the last
    dropped) and its precision and log-determinant recomputed with the junction-tree formulas, so
    that they agree with its blocks -- a forgery only the precision itself can expose."""
    from sdtg.structure import StructuredGaussian
    j, m = next((j, m) for j, row in enumerate(model.covariances_) for m, g in enumerate(row)
                if g.separators)
    g = model.covariances_[j][m]
    seps, covs = list(g.separators), [c * sep_scale for c in g.separator_covs]
    if drop_last:
        seps, covs = seps[:-1], covs[:-1]
    forged = StructuredGaussian(g.structure, g.dim, list(g.cliques), seps, list(g.clique_covs), covs,
                                g.basis, g.max_condition)
    out = forged.to_arrays()
    out["precision"], out["logdet"] = forged.precision_, np.array(forged.logdet_)
    return f"cov_{j}_{m}__", out


def _member_edit(name, value):
    def craft(npz, js, model):
        arrays = arrays_of(npz)
        arrays[name] = value
        write_npz(npz, arrays)
        rehash(npz, js)
    return craft


def _json_edit(edit):
    def craft(npz, js, model):
        meta = json.loads(js.read_text())
        edit(meta)
        rehash(npz, js, meta)
    return craft


def _bomb(name, listed):
    def craft(npz, js, model):
        arrays = arrays_of(npz)
        if listed:
            del arrays[name]
        write_npz(npz, arrays, deflated={name: bomb()})
        rehash(npz, js)
    return craft


def _separators(**forgery):
    def craft(npz, js, model):
        prefix, parts = forged_separators(model, **forgery)
        arrays = arrays_of(npz)
        arrays.update({prefix + k: v for k, v in parts.items()})
        write_npz(npz, arrays)
        rehash(npz, js)
    return craft


def _overlap(npz, js, model):
    overlapping(npz, "cov_0_0__clique_index")
    rehash(npz, js)


def _padded_json(npz, js, model):
    js.write_text(js.read_text() + " " * (5 * 2 ** 20))


#: Every kind of crafted file, by name: ``craft(npz, js, model)`` rewrites a saved model in place.
CRAFTED = {
    "honest": lambda npz, js, model: None,
    "cov dim = 6000": _member_edit("cov_0_1__dim", np.array(6000)),
    "cov dim = 1e6": _member_edit("cov_0_1__dim", np.array(10 ** 6)),
    "1 MB member -> 1 GB (listed)": _bomb("cov_1_0__clique_values", listed=True),
    "1 MB member -> 1 GB (unlisted)": _bomb("payload", listed=False),
    "small unlisted member": _member_edit("payload", np.zeros(3)),
    "overlapping members": _overlap,
    "json 5 MB of whitespace": _padded_json,
    "json 200k containers": _json_edit(lambda m: m.update(history=[{} for _ in range(200_000)])),
    "history entry not a dict": _json_edit(lambda m: m["history"].insert(1, 3.5)),
    "style_scale not numeric": _json_edit(lambda m: m["fitted"].update(style_scale="abc")),
    "shapes.n_features = 1e6": _json_edit(lambda m: m["shapes"].update(n_features=10 ** 6)),
    "separators x1.2": _separators(sep_scale=1.2),
    "separators x2": _separators(sep_scale=2.0),
    "separator dropped": _separators(drop_last=True),
}
