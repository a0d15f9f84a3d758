"""The npz half of a model file, read member by member against what its json predicts.

``numpy.load`` decompresses a member before anyone can look at its shape, and reads members
the caller never asked for.  Here nothing is allocated for a member until its zip directory
entry and its npy header agree with the prediction: the member must be listed, stored
uncompressed (as :func:`numpy.savez` writes it, so its size on disk is its size in memory),
not overlap another, and carry exactly the dtype and shape the json implies, with a declared
size equal to header + data.  What a file can make the loader allocate is then bounded by the
file's own size, never by what it declares.
"""
from __future__ import annotations

import hashlib
import io
import math
import zipfile
from pathlib import Path

import numpy as np
from numpy.lib import format as npy

from sdtg.model.file_schema import ModelFileError, read_bounded, shown

#: Largest npz accepted (a 64-state x 8-component full-covariance model of D = 1000 is ~1 GB).
MAX_NPZ_BYTES = 4 * 2 ** 30
#: Array data is copied out of the archive in chunks of this size (as numpy.load does).
READ_CHUNK = 16 * 2 ** 20
#: Fixed part of a zip local file header (before its name and extra field).
LOCAL_HEADER_BYTES = 30
#: dtype kinds the format uses: float64 values, int64 (or int32) sizes and indices.
DTYPES = {"f": (np.dtype(np.float64),), "i": (np.dtype(np.int64), np.dtype(np.int32))}


def read_payload(npz_path: Path, expected_sha256: str, json_name: str) -> bytes:
    """The npz's bytes, refused if larger than :data:`MAX_NPZ_BYTES` or not the recorded digest."""
    payload = read_bounded(npz_path, MAX_NPZ_BYTES, "MAX_NPZ_BYTES", "a model's arrays are")
    digest = hashlib.sha256(payload).hexdigest()
    if digest != expected_sha256:
        raise ModelFileError(npz_path, "",
                             f"contents do not match {json_name} (SHA-256 {digest[:12]}... "
                             f"!= recorded npz_sha256 {expected_sha256[:12]}...): the file "
                             f"is corrupted, truncated or from another save")
    return payload


class NpzArchive:
    """The members of an npz payload, each read only after its directory entry and header are checked.

    Parameters
    ----------
    payload : bytes
        The whole npz (already size-bounded and digest-checked).
    npz_path : Path
        For error messages.
    listed : list of str
        The array names the json lists: the archive must hold exactly these (as ``<name>.npy``).
    origin : str
        Where the predicted shapes come from, for error messages (e.g. "from m.json shapes {...}").

    Raises
    ------
    ModelFileError
        If the payload is not a zip archive, holds a member not listed or lacks one, or a
        member is compressed, encrypted, overlaps another or declares a size its place in
        the archive cannot hold.
    """

    def __init__(self, payload: bytes, npz_path: Path, listed, origin: str):
        self.path, self.origin = npz_path, origin
        try:
            self._zip = zipfile.ZipFile(io.BytesIO(payload))
        except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as e:
            raise ModelFileError(npz_path, "", f"cannot be read as a numpy npz archive ({e})") from None
        infos = self._zip.infolist()
        names = [i.filename for i in infos]
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise ModelFileError(npz_path, dup, f"holds member {shown(dup)} more than once")
        wanted = {f"{name}.npy" for name in listed}
        extra = sorted(set(names) - wanted)
        if extra:
            raise ModelFileError(npz_path, extra[0], f"holds member {shown(extra[0])}, which the json "
                                 f"does not list (an npz is read only as far as its json describes it)")
        missing = sorted(n[:-4] for n in wanted - set(names))
        if missing:
            raise ModelFileError(npz_path, missing[0], f"missing arrays {missing[:5]}")
        for info in infos:
            field = info.filename[:-4]
            if info.compress_type != zipfile.ZIP_STORED:
                raise ModelFileError(npz_path, field, f"member {info.filename!r} is compressed (zip "
                                     f"method {info.compress_type}); model files store members "
                                     f"uncompressed (numpy.savez), so that no member can declare "
                                     f"more memory than the file holds")
            if info.flag_bits & 0x1:
                raise ModelFileError(npz_path, field, f"member {info.filename!r} is encrypted")
            if info.compress_size != info.file_size:
                raise ModelFileError(npz_path, field, f"member {info.filename!r} is stored with "
                                     f"{info.compress_size} bytes but declares {info.file_size}")
        # Members must occupy disjoint stretches before the central directory: several
        # directory entries pointing at one block of data would read it many times over.
        order = sorted(infos, key=lambda i: i.header_offset)
        ends = [i.header_offset + LOCAL_HEADER_BYTES + len(i.filename) + i.compress_size for i in order]
        limits = [i.header_offset for i in order[1:]] + [self._zip.start_dir]
        for info, end, limit in zip(order, ends, limits):
            if end > limit:
                raise ModelFileError(npz_path, info.filename[:-4], f"member {info.filename!r} "
                                     f"({info.compress_size} bytes at offset {info.header_offset}) "
                                     f"overlaps the next member or the zip directory")
        self._infos = {i.filename[:-4]: i for i in infos}

    def __contains__(self, name: str) -> bool:
        return name in self._infos

    def read(self, name: str, shape, kind: str) -> np.ndarray:
        """Member ``name`` after its header matches ``shape`` and dtype ``kind``.

        Parameters
        ----------
        name : str
        shape : tuple of int, or (None, low, high)
            The exact shape; or a vector whose length lies in [low, high].
        kind : {"f", "i"}
            float64, or int64/int32 (:data:`DTYPES`).
        """
        info = self._infos[name]
        try:
            with self._zip.open(info) as fp:
                header_shape, fortran, dtype, header_bytes = self._header(fp, name)
                self._check_header(name, header_shape, dtype, shape, kind)
                count = math.prod(header_shape)
                nbytes = count * dtype.itemsize
                if info.file_size != header_bytes + nbytes:
                    raise ModelFileError(self.path, name, f"member {info.filename!r} declares "
                                         f"{info.file_size} bytes; its npy header says "
                                         f"{header_bytes} + {nbytes} (shape {header_shape}, {dtype})")
                flat = np.empty(count, dtype=dtype)
                raw, pos = flat.view(np.uint8), 0
                while pos < nbytes:
                    chunk = fp.read(min(READ_CHUNK, nbytes - pos))
                    if not chunk:
                        raise ModelFileError(self.path, name, f"member {info.filename!r} ends after "
                                             f"{pos} of {nbytes} data bytes")
                    raw[pos:pos + len(chunk)] = np.frombuffer(chunk, dtype=np.uint8)
                    pos += len(chunk)
        except (zipfile.BadZipFile, EOFError, OSError) as e:
            raise ModelFileError(self.path, name, f"member {info.filename!r} cannot be read "
                                 f"({e})") from None
        # The same layout numpy.load gives (a Fortran-order array stays Fortran-contiguous).
        if fortran:
            return flat.reshape(header_shape[::-1]).transpose()
        return flat.reshape(header_shape)

    def _header(self, fp, name):
        try:
            version = npy.read_magic(fp)
            if version == (1, 0):
                shape, fortran, dtype = npy.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, fortran, dtype = npy.read_array_header_2_0(fp)
            else:
                raise ValueError(f"npy format version {version} (model files use 1.0 or 2.0)")
        except (ValueError, SyntaxError, TypeError) as e:
            raise ModelFileError(self.path, name, f"member '{name}.npy' is not a plain npy array "
                                 f"({e})") from None
        return tuple(int(n) for n in shape), bool(fortran), dtype, fp.tell()

    def _check_header(self, name, header_shape, dtype, shape, kind):
        if dtype not in DTYPES[kind]:
            expected = " or ".join(str(d) for d in DTYPES[kind])
            raise ModelFileError(self.path, name, f"array {name!r} has dtype {dtype}, expected "
                                 f"{expected}")
        if isinstance(shape, tuple) and shape and shape[0] is None:
            _, low, high = shape
            if len(header_shape) != 1 or not low <= header_shape[0] <= high:
                raise ModelFileError(self.path, name, f"array {name!r} has shape {header_shape}, "
                                     f"expected a vector of {low} to {high} entries {self.origin}")
        elif header_shape != tuple(shape):
            raise ModelFileError(self.path, name, f"array {name!r} has shape {header_shape}, expected "
                                 f"{tuple(shape)} {self.origin}")

    def close(self):
        self._zip.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
