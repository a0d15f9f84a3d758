"""Fuzzing read_bvh with mutated real takes and hostile synthetic files.

Every case runs in a forked child under resource limits: 1 GiB of address space above
what the test process already maps, and 5 s of CPU time. The only acceptable outcomes are
a :class:`BVHError` (with a line inside the file) or a motion that is usable: finite world
positions and End Sites, a finite frame rate, and as many frames as ``Frames:`` declares.
A MemoryError, any other exception, or a child killed for its CPU time fails the test,
with the seed and case number that reproduce it. Cases are drawn from a seeded RNG.
"""
from __future__ import annotations

import os
import pickle
import re
import resource
import signal

import numpy as np
import pytest

from sdtg.motion import BVHError, read_bvh

SEED = 20261216
MEMORY_HEADROOM = 2**30  # bytes of address space a case may add
CPU_SECONDS = 5
MAX_INPUT = 4 * 2**20  # inputs are kept below this size (the bound the limits are meant for)

EXTREME_NUMBERS = [b"1e308", b"-1e308", b"1.7976931348623157e308", b"5e-324", b"nan", b"-inf", b"-0",
                   b"1e100", b"1.1e100", b"99999999999999999999", b"0x10", b"1_0", b"", b"1e", b"--1",
                   b"\xff", b"\xc3", b"1e-400", b"3" * 400]
VOCABULARY = [b"{", b"}", b"End Site", b"JOINT x", b"ROOT y", b"MOTION", b"HIERARCHY", b"Frames: 5",
              b"Frame Time: 0", b"CHANNELS 3 Xrotation Yrotation Zrotation", b"CHANNELS 0",
              b"CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", b"OFFSET 1 2 3",
              b"\xef\xbb\xbf", b"\x00", b"\r", b"JOINT " + b"n" * 5000, b"0 " * 3000]
FRAME_COUNTS = [b"0", b"1", b"2", b"1000000000", b"1" + b"0" * 30, b"-1", b"1e20", b"9" * 5000]
NUMBER = re.compile(rb"-?\d+(?:\.\d+)?(?:e-?\d+)?")


def _mutate(data: bytes, rng: np.random.Generator) -> bytes:
    """One random edit of the file's bytes."""
    op = int(rng.integers(10))
    n = len(data)
    pos = int(rng.integers(0, n + 1))
    if op == 0 and n:  # flip bytes
        b = bytearray(data)
        for i in rng.integers(0, n, int(rng.integers(1, 8))):
            b[i] = int(rng.integers(256))
        return bytes(b)
    if op == 1:  # delete a span
        return data[:pos] + data[pos + int(rng.integers(1, 200)):]
    if op == 2:  # duplicate a span
        span = data[pos:pos + int(rng.integers(1, 2000))]
        return data[:pos] + span * int(rng.integers(1, 4)) + data[pos:]
    if op == 3:  # an extreme number in place of a real one
        found = list(NUMBER.finditer(data))
        if found:
            m = found[int(rng.integers(len(found)))]
            return data[:m.start()] + EXTREME_NUMBERS[int(rng.integers(len(EXTREME_NUMBERS)))] + data[m.end():]
    if op == 4:  # swap two lines
        lines = data.split(b"\n")
        i, j = rng.integers(0, len(lines), 2)
        lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines)
    if op == 5:  # truncate
        return data[:pos]
    if op == 6:  # insert a line from the format's vocabulary
        lines = data.split(b"\n")
        lines.insert(int(rng.integers(0, len(lines) + 1)), VOCABULARY[int(rng.integers(len(VOCABULARY)))])
        return b"\n".join(lines)
    if op == 7:  # another frame count
        return re.sub(rb"(?i)(frames\s*:\s*)\S*", lambda m: m.group(1) + FRAME_COUNTS[int(rng.integers(len(FRAME_COUNTS)))],
                      data, count=1)
    if op == 8:  # other line ends
        return data.replace(b"\n", [b"\r", b"\r\n", b"\n\n"][int(rng.integers(3))])
    # bytes that are not UTF-8, or a byte-order mark, somewhere
    return data[:pos] + [b"\xff\xfe", b"\xed\xa0\x80", b"\xef\xbb\xbf", b"\xc3("][int(rng.integers(4))] + data[pos:]


def _mutants(seeds: list[bytes], n_cases: int, rng: np.random.Generator):
    for _ in range(n_cases):
        data = seeds[int(rng.integers(len(seeds)))]
        for _ in range(int(rng.integers(1, 4))):
            data = _mutate(data, rng)
        yield data[:MAX_INPUT]


def _vm_bytes() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    raise RuntimeError("no VmSize in /proc/self/status")


def _check_in_child(path: str) -> tuple:
    """What reading ``path`` gave: ('error', line), ('ok', None) or ('bad', description)."""
    try:
        m = read_bvh(path)
    except BVHError as err:
        return ("error", err.line)
    except BaseException as err:  # noqa: BLE001  (anything else is the finding)
        return ("bad", f"{type(err).__name__}: {err}")
    text = open(path, "rb").read().decode("utf-8", "replace").replace("\r\n", "\n").replace("\r", "\n")
    declared = re.search(r"(?im)^\s*frames\s*:\s*(\S+)", text)
    problems = []
    if declared is None or int(declared.group(1)) != m.n_frames:
        problems.append(f"{m.n_frames} frames read, 'Frames:' says {declared and declared.group(1)!r}")
    if not np.isfinite(m.fps):
        problems.append(f"fps {m.fps}")
    if not np.isfinite(m.world_positions()).all():
        problems.append("non-finite world positions")
    if not all(np.isfinite(p).all() for p in m.end_site_positions().values()):
        problems.append("non-finite End Sites")
    return ("bad", "; ".join(problems)) if problems else ("ok", None)


def _run_limited(path: str) -> tuple:
    """Run :func:`_check_in_child` in a forked child under the memory and CPU limits."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child
        code = 0
        try:
            os.close(r)
            limit = _vm_bytes() + MEMORY_HEADROOM  # measured in the child: what it maps now
            resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
            resource.setrlimit(resource.RLIMIT_CPU, (CPU_SECONDS, CPU_SECONDS + 1))
            with os.fdopen(w, "wb") as out:
                out.write(pickle.dumps(_check_in_child(path)))
        except BaseException:  # noqa: BLE001
            code = 1
        os._exit(code)
    os.close(w)
    with os.fdopen(r, "rb") as inp:
        payload = inp.read()
    _, status = os.waitpid(pid, 0)
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        what = "CPU time limit" if sig in (signal.SIGXCPU, signal.SIGKILL) else f"signal {sig}"
        return ("bad", f"killed by {what}")
    if not payload:
        return ("bad", f"child exited with status {os.WEXITSTATUS(status)} and no result")
    return pickle.loads(payload)


def _fuzz(tmp_path, cases, label):
    failures = []
    for k, data in enumerate(cases):
        path = tmp_path / f"{label}_{k}.bvh"
        path.write_bytes(data)
        outcome, detail = _run_limited(str(path))
        n_lines = data.count(b"\n") + data.count(b"\r") - data.count(b"\r\n") + 1
        if outcome == "bad":
            failures.append(f"{label} case {k} (seed {SEED}): {detail}")
        elif outcome == "error" and not (detail is not None and 1 <= detail <= n_lines):
            failures.append(f"{label} case {k} (seed {SEED}): BVHError at line {detail} of {n_lines}")
        else:
            path.unlink()
    assert not failures, "\n".join(failures[:20])
    return k + 1


# ---------------------------------------------------------------------------
# seeds
# ---------------------------------------------------------------------------
def _crop(text: bytes, n_frames: int) -> bytes:
    """The header and the first ``n_frames`` frame lines, with ``Frames:`` to match."""
    head, _, body = text.partition(b"Frame Time:")
    time_line, _, frames = body.partition(b"\n")
    head = re.sub(rb"(?i)(frames\s*:\s*)\d+", rb"\g<1>" + str(n_frames).encode(), head, count=1)
    return head + b"Frame Time:" + time_line + b"\n" + b"\n".join(frames.split(b"\n")[:n_frames]) + b"\n"


SMALL = b"""HIERARCHY
ROOT Hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT Spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Zrotation Xposition Xrotation Yposition Yrotation Zposition
\t\tJOINT Tip
\t\t{
\t\t\tOFFSET 0 5 0
\t\t\tCHANNELS 0
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 5 0
\t\t\t}
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.033333
0 0 0 90 0 0 10 0 0 10 0 0
1 0 0 90 0 0 20 0 0 10 0 0
2 0 0 90 0 0 30 0 0 10 0 0
"""


def _hostile() -> list[bytes]:
    """Synthetic files built to cost time or memory, or to break later if accepted."""
    zero = b"HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n}\nMOTION\nFrames: %s\nFrame Time: 0.01\n"
    kids = b"".join(b"JOINT c%d\n{\nOFFSET 0 1 0\nCHANNELS 0\n}\n" % k for k in range(3000))
    star0 = (b"HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 0\n" + kids + b"}\nMOTION\nFrames: 100000\n"
             b"Frame Time: 0.01\n" + b"\n" * 100000)
    deep = (b"HIERARCHY\n" + b"".join(b"%s j%d\n{\nOFFSET 0 1 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
                                      % (b"ROOT" if j == 0 else b"JOINT", j) for j in range(20000))
            + b"}\n" * 20000 + b"MOTION\nFrames: 1\nFrame Time: 0.01\n" + b"1e308 " * 60000 + b"\n")
    braces = b"HIERARCHY\nROOT a\n" + b"{\n" * 200000 + b"MOTION\n"
    wide_line = SMALL.replace(b"2 0 0 90 0 0 30 0 0 10 0 0", b"0 " * 500000)
    return [
        zero % b"100000000", zero % b"100000000000000000000", zero % b"1e20", zero % (b"9" * 100000),
        zero % b"3" + b"\n\ngarbage\n", star0, deep, braces, wide_line,
        SMALL.replace(b"Frame Time: 0.033333", b"Frame Time: 5e-324"),
        SMALL.replace(b"Frame Time: 0.033333", b"Frame Time: -1"),
        SMALL.replace(b"OFFSET 0 10 0", b"OFFSET 0 1.7976931348623157e308 0"),
        SMALL.replace(b"0 0 0 90 0 0 10", b"1e308 1e308 1e308 90 0 0 10"),
        b"\xef\xbb\xbf" + SMALL, SMALL.replace(b"Spine", b"Sp\xffine"), SMALL.replace(b"Hips", b"Hi\x00ps"),
        SMALL.replace(b"Tip", b"T" * 1_000_000), SMALL.replace(b"\n", b"\r"),
    ]


# ---------------------------------------------------------------------------
# the tests
# ---------------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.shared_data
def test_mutated_real_takes_raise_only_bvh_error(tmp_path, bandai_files):
    rng = np.random.default_rng(SEED)
    seeds = [_crop(p.read_bytes(), 30) for p in bandai_files]
    assert all(read_bvh_bytes_ok(tmp_path, s) for s in seeds[:3])  # the seeds themselves are fine
    assert _fuzz(tmp_path, _mutants(seeds, 150, rng), "real") == 150


def read_bvh_bytes_ok(tmp_path, data: bytes) -> bool:
    path = tmp_path / "seed.bvh"
    path.write_bytes(data)
    return read_bvh(path).n_frames == 30


def test_hostile_files_raise_only_bvh_error_within_limits(tmp_path):
    cases = _hostile()
    assert all(len(c) <= MAX_INPUT for c in cases)
    assert _fuzz(tmp_path, cases, "hostile") == len(cases)


@pytest.mark.slow
def test_mutated_synthetic_files_raise_only_bvh_error(tmp_path):
    rng = np.random.default_rng(SEED + 1)
    seeds = [SMALL, SMALL.replace(b"\n", b"\r\n"), b"\xef\xbb\xbf" + SMALL] + _hostile()[4:6]
    assert _fuzz(tmp_path, _mutants(seeds, 200, rng), "synthetic") == 200


def test_the_limits_catch_what_they_are_for(tmp_path):
    # the harness itself: an allocation beyond the headroom and a busy loop are both caught
    original = read_bvh
    try:
        globals()["read_bvh"] = lambda path: np.ones(MEMORY_HEADROOM // 8 + 2**23)
        assert _run_limited(str(tmp_path / "x"))[0] == "bad"
        assert "MemoryError" in _run_limited(str(tmp_path / "x"))[1]
        globals()["read_bvh"] = lambda path: exec("while True: pass")
        assert _run_limited(str(tmp_path / "x")) == ("bad", "killed by CPU time limit")
    finally:
        globals()["read_bvh"] = original
