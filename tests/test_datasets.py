"""sdtg.datasets without the network: the shared takes served from a loopback HTTP server.

The server's folder is a tree of symbolic links made at test time in tmp_path, laid out as the
registry's paths (``dataset/Bandai-Namco-Research-Motiondataset-1/data/<file>``) and pointing at
the shared files; nothing is copied. Every request is counted, so "no request" is checked.
"""
from __future__ import annotations

import hashlib
import http.server
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sdtg.datasets import (
    LICENSE_FILE,
    DatasetError,
    fetch,
    get_spec,
    locate,
    read_checksums,
    registry,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
NAME = "bandai_dataset1_walk"
SHARED_REGISTRY = REPO_ROOT.parent / "shared" / "data" / "mocap" / "registry"

pytestmark = pytest.mark.shared_data


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class _Server:
    """A loopback HTTP server of one folder, in a thread, that records the paths it served."""

    def __init__(self, root: Path, delay: float = 0.0):
        served = self.requests = []

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *a, **kw):
                super().__init__(*a, directory=str(root), **kw)

            def do_GET(self):
                served.append(self.path)
                time.sleep(delay)
                super().do_GET()

            def log_message(self, *a):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture(scope="module")
def spec():
    return get_spec(NAME)


@pytest.fixture(scope="module")
def mirror(mocap_dir, spec, tmp_path_factory):
    """A folder laid out as the registry's paths, of links to the shared files."""
    root = tmp_path_factory.mktemp("mirror")
    for local, (path, _) in spec.files.items():
        (root / path).parent.mkdir(parents=True, exist_ok=True)
        (root / path).symlink_to(mocap_dir / NAME / local)
    return root


@pytest.fixture
def server(mirror):
    s = _Server(mirror)
    yield s
    s.close()


def test_packaged_registry_is_the_shared_checksums_and_pins_the_commit(spec):
    assert spec.base_url == ("https://raw.githubusercontent.com/BandaiNamcoResearchInc/Bandai-Namco-Research-"
                             "Motiondataset/74ead3ba1ae4696404e6086233779f60de8bf9ef/")
    for name in ("bandai_dataset1_walk", "bandai_dataset2_walk"):
        s = registry()[name]
        shared = read_checksums(SHARED_REGISTRY / f"{name}.sha256")
        assert {p: d for p, d in s.files.values()} == shared
        assert all(local == Path(p).name for local, (p, _) in s.files.items())   # flat folder of takes
        assert s.license.name == "CC BY-NC 4.0"
    assert len(spec.files) == 30 and get_spec("bandai2").name == "bandai_dataset2_walk"


def test_fetch_then_a_cache_hit_makes_no_request(server, spec, tmp_path, mocap_dir, capsys):
    folder = fetch(NAME, dest=tmp_path, base_url=server.url)
    assert folder == tmp_path / NAME
    assert sorted(server.requests) == sorted("/" + p for p, _ in spec.files.values())
    for local, (_, digest) in spec.files.items():
        assert sha256(folder / local) == digest == sha256(mocap_dir / NAME / local)
    licence = (folder / LICENSE_FILE).read_text()
    assert "CC BY-NC 4.0" in licence and "(c) 2022 Bandai Namco Research Inc." in licence
    err = capsys.readouterr().err
    assert "License: CC BY-NC 4.0" in err and "Attribution: (c) 2022 Bandai Namco Research Inc." in err
    assert not [p for p in folder.iterdir() if p.name.startswith("tmp")]

    server.requests.clear()
    assert fetch(NAME, dest=tmp_path, base_url=server.url) == folder
    assert server.requests == []
    # the same without any server at all: offline once cached
    assert fetch(NAME, dest=tmp_path, base_url="http://127.0.0.1:9/") == folder


def test_a_corrupted_or_partial_cached_file_is_fetched_again(server, spec, tmp_path):
    folder = fetch(NAME, dest=tmp_path, base_url=server.url, quiet=True)
    bad, partial = sorted(spec.files)[3], sorted(spec.files)[7]
    good = sha256(folder / bad)
    data = bytearray((folder / bad).read_bytes())
    data[100] ^= 0x01                                    # one flipped bit
    (folder / bad).write_bytes(bytes(data))
    (folder / partial).write_bytes((folder / partial).read_bytes()[:1000])   # an interrupted download
    assert locate(NAME, [tmp_path]) is None              # not used as it is
    server.requests.clear()
    fetch(NAME, dest=tmp_path, base_url=server.url, quiet=True)
    assert sorted(server.requests) == sorted("/" + spec.files[n][0] for n in (bad, partial))
    assert sha256(folder / bad) == good and sha256(folder / partial) == spec.files[partial][1]


def test_a_wrong_checksum_is_refused_and_nothing_stored(server, spec, tmp_path, monkeypatch):
    # a user-registered data set whose checksum is not that of the served file
    local = sorted(spec.files)[0]
    path, digest = spec.files[local]
    wrong = "0" * 64
    (tmp_path / "mine.toml").write_text(
        f'name = "mine"\nbase_url = "https://example.invalid/"\n[files]\n"{path}" = "{wrong}"\n'
        '[license]\nname = "CC BY-NC 4.0"\n')
    monkeypatch.setenv("SDTG_DATASETS", str(tmp_path / "mine.toml"))
    assert "mine" in registry()
    with pytest.raises(DatasetError) as err:
        fetch("mine", dest=tmp_path / "cache", base_url=server.url, retries=0, quiet=True)
    msg = str(err.value)
    assert "\n" not in msg and f"has sha256 {digest}" in msg and f"expects {wrong}" in msg and "refused" in msg
    assert not (tmp_path / "cache" / "mine" / local).exists()
    assert not [p for p in (tmp_path / "cache" / "mine").iterdir() if p.name.startswith("tmp")]


def test_an_unreachable_server_is_one_line(spec, tmp_path):
    with pytest.raises(DatasetError) as err:
        fetch(NAME, dest=tmp_path, base_url="http://127.0.0.1:9/", retries=0, quiet=True)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"cannot fetch data set {NAME}: 127.0.0.1:9 is unreachable (")
    assert f"30 of 30 files not in {tmp_path / NAME}" in msg
    # the command line: exit status 1, one line on stderr
    proc = subprocess.run([sys.executable, "-m", "sdtg.datasets", "fetch", "bandai1", "--dest", str(tmp_path),
                           "--base-url", "http://127.0.0.1:9/", "--retries", "0"],
                          capture_output=True, text=True, cwd=REPO_ROOT, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert proc.returncode == 1
    assert [line for line in proc.stderr.splitlines() if line.startswith("error:")] == [f"error: {msg}"]


def test_two_processes_fetching_at_once_download_each_file_once(mirror, spec, tmp_path):
    slow = _Server(mirror, delay=0.02)            # ~0.6 s of downloading: the two processes overlap
    try:
        cmd = [sys.executable, "-m", "sdtg.datasets", "fetch", NAME, "--dest", str(tmp_path),
               "--base-url", slow.url]
        env = {**os.environ, "PYTHONPATH": str(REPO_ROOT)}
        procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
                 for _ in range(2)]
        outs = [p.communicate(timeout=300) for p in procs]
    finally:
        slow.close()
    assert [p.returncode for p in procs] == [0, 0], [o[1] for o in outs]
    assert [o[0].strip() for o in outs] == [str(tmp_path / NAME)] * 2
    assert sorted(slow.requests) == sorted("/" + p for p, _ in spec.files.values())   # each once
    folder = tmp_path / NAME
    for local, (_, digest) in spec.files.items():
        assert sha256(folder / local) == digest
    assert sorted(p.name for p in folder.iterdir()) == sorted([*spec.files, LICENSE_FILE, ".lock"])


def test_a_verified_copy_elsewhere_is_used_as_it_is(mocap_dir, tmp_path):
    # the shared folder is laid out as a data root: found without a request and without copying
    assert fetch(NAME, dest=tmp_path, base_url="http://127.0.0.1:9/", search=[mocap_dir]) == mocap_dir / NAME
    assert not (tmp_path / NAME).exists()


def test_bad_registry_entries_name_the_file(tmp_path, monkeypatch):
    (tmp_path / "bad.sha256").write_text("1234  a.bvh\n")
    (tmp_path / "bad.toml").write_text('name = "bad"\nbase_url = "https://x/"\nchecksums = "bad.sha256"\n'
                                       '[license]\nname = "x"\n')
    monkeypatch.setenv("SDTG_DATASETS", str(tmp_path))
    with pytest.raises(DatasetError, match=r"bad\.sha256:1: expected 'sha256  path'"):
        registry()
    monkeypatch.setenv("SDTG_DATASETS", str(tmp_path / "nope.toml"))
    with pytest.raises(DatasetError, match="nope.toml does not exist"):
        registry()
    monkeypatch.delenv("SDTG_DATASETS")
    with pytest.raises(DatasetError, match="no data set named 'bandai3'; registered: bandai_dataset1_walk"):
        get_spec("bandai3")
