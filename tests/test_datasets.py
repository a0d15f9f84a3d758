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


@pytest.fixture(scope="module")
def shared_registry() -> Path:
    """The shared folder's checksum lists; skips with its reason when the shared folder is absent
    (a fresh clone), as the ``mocap_dir`` fixture does (under SDTG_REQUIRE_ALL=1 the skip fails)."""
    if not SHARED_REGISTRY.is_dir():
        pytest.skip(f"{SHARED_REGISTRY} not found: the shared checksum lists come with the shared folder only")
    return SHARED_REGISTRY


def test_packaged_registry_is_the_shared_checksums_and_pins_the_commit(spec, shared_registry):
    assert spec.base_url == ("https://raw.githubusercontent.com/BandaiNamcoResearchInc/Bandai-Namco-Research-"
                             "Motiondataset/74ead3ba1ae4696404e6086233779f60de8bf9ef/")
    for name in ("bandai_dataset1_walk", "bandai_dataset2_walk"):
        s = registry()[name]
        shared = read_checksums(shared_registry / f"{name}.sha256")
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
        assert (folder / local).stat().st_size == spec.sizes[local]        # the packaged sizes are right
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


# -- the data configs: data=bandai1 / bandai2, data.unit, data.heldout_files, run params --------------

def _data_cfg(overrides):
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    import experiments  # noqa: F401  (resolvers)
    from experiments.paths import CONF_DIR

    GlobalHydra.instance().clear()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=paper", *overrides])
    return OmegaConf.to_container(cfg, resolve=True)["data"]


@pytest.fixture
def empty_machine(tmp_path, monkeypatch):
    """No shared folder and an empty cache: what a fresh machine sees."""
    monkeypatch.setenv("SDTG_MOCAP_DIR", str(tmp_path / "no-shared"))
    monkeypatch.setenv("SDTG_DATA_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_data_bandai1_fetches_on_first_use_then_runs_offline(server, empty_machine, monkeypatch):
    from experiments.data import load_dataset

    monkeypatch.setenv("SDTG_DATA_MIRROR", server.url)
    cfg = _data_cfg(["data=bandai1"])
    data = load_dataset(cfg)
    assert len(server.requests) == 30 and (empty_machine / NAME / LICENSE_FILE).is_file()
    # the pair the shared-folder config chooses (docs/experiments.md): anchor and farthest in hand height
    assert [t.name for t in data.train] == ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_002.bvh"]
    server.requests.clear()
    monkeypatch.setenv("SDTG_DATA_MIRROR", "http://127.0.0.1:9/")      # offline now
    assert [t.name for t in load_dataset(cfg).train] == [t.name for t in data.train]
    assert server.requests == []


def test_data_bandai2_offline_is_refused_in_one_line(empty_machine, monkeypatch):
    from experiments.data import load_dataset
    from experiments.errors import ConfigError

    monkeypatch.setenv("SDTG_DATA_MIRROR", "http://127.0.0.1:9/")
    with pytest.raises(ConfigError) as err:
        load_dataset(_data_cfg(["data=bandai2"]))
    msg = str(err.value)
    assert err.value.key == "data.dataset" and "\n" not in msg
    assert msg.startswith("data.dataset = bandai_dataset2_walk: cannot fetch data set bandai_dataset2_walk: "
                          "127.0.0.1:9 is unreachable")
    assert "14 of 14 files not in" in msg and "data.folder" in msg


def test_heldout_files_work_with_files_null_and_never_train(mocap_dir):
    from experiments.data import load_dataset

    held = ["dataset-1_walk_musical_002.bvh", "dataset-1_walk_sad_001.bvh"]
    cfg = _data_cfg(["data=bvh", f"data.folder={mocap_dir / NAME}", f"data.heldout_files=[{','.join(held)}]"])
    data = load_dataset(cfg)
    assert [t.name for t in data.heldout] == held
    # musical_002 was the farthest partner; held out, the next farthest in hand height trains
    # (musical_001, 31.3 cm against musical_002's 33.1 cm in the docs' table)
    assert [t.name for t in data.train] == ["dataset-1_walk_normal_001.bvh", "dataset-1_walk_musical_001.bvh"]
    lo, hi = data.scale
    for t in data.heldout:
        assert t.theta[0] == pytest.approx((t.measured - lo) / (hi - lo))
    p = data.run_params()
    assert p["data.train.1.name"] == "dataset-1_walk_musical_001.bvh" and p["data.train.1.label"] == "musical"
    assert p["data.train.0.theta"] == 0.0 and p["data.train.1.theta"] == 1.0
    assert p["data.train.1.measured"] == pytest.approx(hi)
    assert [p[f"data.heldout.{i}.name"] for i in range(2)] == held
    assert p["data.heldout.0.theta"] == pytest.approx(data.heldout[0].theta[0])
    assert p["data.n_train"] == 2 and p["data.n_heldout"] == 2 and p["data.metres_per_unit"] == 0.01
    assert all(isinstance(v, (str, int, float)) for v in p.values())


def test_data_unit_overrides_the_guess_as_a_name_or_a_number(mocap_dir):
    from experiments.data import load_dataset
    from experiments.errors import ConfigError

    base = ["data=bvh", f"data.folder={mocap_dir / NAME}"]
    cm = load_dataset(_data_cfg(base))
    assert cm.train[0].motion.unit == "cm"                       # guessed
    # the same numbers read as inches: every length, hence the measured hand height, x 2.54
    inch = load_dataset(_data_cfg([*base, "data.unit=in", "data.scale=raw"]))
    raw = load_dataset(_data_cfg([*base, "data.scale=raw"]))
    assert inch.train[0].measured == pytest.approx(raw.train[0].measured * 2.54, rel=1e-9)
    num = load_dataset(_data_cfg([*base, "data.unit=0.0254", "data.scale=raw"]))
    assert num.train[0].motion.unit == 0.0254 and num.train[0].measured == pytest.approx(inch.train[0].measured)
    with pytest.raises(ConfigError, match=r"^data\.unit = furlong: expected null .* or metres per file unit"):
        load_dataset(_data_cfg([*base, "data.unit=furlong"]))


def test_command_line_list_and_a_verified_fetch(server, tmp_path, monkeypatch, capsys):
    from sdtg.datasets.cli import main

    monkeypatch.setenv("SDTG_DATA_DIR", str(tmp_path))
    assert main(["list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"data root: {tmp_path}"
    assert "bandai_dataset1_walk (alias bandai1): 30 files, CC BY-NC 4.0, not cached" in out
    assert "bandai_dataset2_walk (alias bandai2): 14 files, CC BY-NC 4.0, not cached" in out
    assert main(["fetch", "bandai1", "--base-url", server.url]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / NAME)
    server.requests.clear()
    assert main(["fetch", "bandai1"]) == 0                       # cached: verified, no request
    err = capsys.readouterr().err
    assert f"30 files verified in {tmp_path / NAME}" in err and "License: CC BY-NC 4.0" in err
    assert server.requests == []
    main(["list"])
    assert f"bandai_dataset1_walk (alias bandai1): 30 files, CC BY-NC 4.0, cached in {tmp_path / NAME}" in \
        capsys.readouterr().out
