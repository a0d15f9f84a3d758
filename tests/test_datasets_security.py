"""sdtg.datasets against a hostile registry, mirror, server or data folder (issue 22, items 1, 4-6).

Self-contained: small data sets of random bytes registered in tmp_path, served by loopback
HTTP servers started here (http.server in a thread) whose handlers misbehave on purpose, so
every case runs on a fresh clone with no shared data and no network.
"""
from __future__ import annotations

import base64
import fcntl
import hashlib
import http.server
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from sdtg.datasets import DatasetError, fetch, file_limit, public_url, read_spec, registry
from sdtg.datasets.fetch import SIZE_MARGIN_BYTES
from sdtg.datasets.storage import TEMP_PREFIX

REPO_ROOT = Path(__file__).resolve().parents[1]
LICENCE = '[license]\nname = "CC0"\n'


def sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def register(tmp_path: Path, name: str, files: dict[str, bytes], *, sizes: bool = False, extra: str = "",
             base_url: str = "https://example.invalid/") -> Path:
    """A registry TOML of data set ``name`` with inline digests of ``files`` (path -> bytes)."""
    lines = [f'name = "{name}"', f'base_url = "{base_url}"', extra]
    if sizes:
        (tmp_path / f"{name}.sizes").write_text("".join(f"{len(b)}  {p}\n" for p, b in files.items()))
        lines.append(f'sizes = "{name}.sizes"')
    lines.append("[files]")
    lines += [f'{json.dumps(p)} = "{sha(b)}"' for p, b in files.items()]      # a TOML basic string
    toml = tmp_path / f"{name}.toml"
    toml.write_text("\n".join(lines) + "\n" + LICENCE)
    return toml


def outside_files(tmp_path: Path, dest: Path) -> list[Path]:
    """Files under ``tmp_path`` but outside ``dest`` that a fetch could have written (not the
    test's own registry and served files)."""
    return sorted(p for p in tmp_path.rglob("*") if p.is_file() and dest not in p.parents
                  and p.parent.name not in ("served", "reg"))


class Server:
    """A loopback HTTP server whose every GET is answered by ``respond(handler)``; it records the
    paths and headers it saw and the body bytes it managed to send."""

    def __init__(self, respond):
        self.requests, self.headers, self.sent = [], [], [0]
        outer = self

        class Handler(http.server.BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_GET(self):
                outer.requests.append(self.path)
                outer.headers.append(dict(self.headers))
                try:
                    respond(self)
                except (BrokenPipeError, ConnectionResetError):
                    pass
                self.close_connection = True

            def send(self, data: bytes):
                self.wfile.write(data)
                self.wfile.flush()
                outer.sent[0] += len(data)

            def log_message(self, *a):
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def serve():
    servers = []

    def start(respond):
        servers.append(Server(respond))
        return servers[-1]

    yield start
    for s in servers:
        s.close()


def files_handler(files: dict[str, bytes]):
    """Serve ``files`` (URL path without the leading '/' -> bytes) with a Content-Length; 404 else."""
    def respond(h):
        body = files.get(h.path.lstrip("/"))
        if body is None:
            h.send_response(404)
            h.send_header("Content-Length", "0")
            h.end_headers()
            return
        h.send_response(200)
        h.send_header("Content-Length", str(len(body)))
        h.end_headers()
        h.send(body)
    return respond


DATA = {"d/x.bin": os.urandom(3000), "d/y.bin": os.urandom(1500)}


# -- 1. every written path stays in the data folder ---------------------------------------------------------

@pytest.mark.parametrize("paths", [
    ["a//{outside}/evil.txt", "a/other.txt"],       # the audit's case: a normalised prefix cut off a raw string
    ["a//x"],                                       # a single entry: used to map to /x
    ["../{outside}/evil.txt"], ["/{outside}/evil.txt"], ["a/../../evil.txt"], ["a/./b.txt"],
    ["a\\..\\evil.txt"], ["a/b/"], ["C:/evil.txt"], ["a/ev\nil.txt"],
])
def test_a_path_that_is_not_plain_is_refused_not_rewritten(tmp_path, paths):
    outside = (tmp_path / "outside").as_posix().lstrip("/")
    files = {p.format(outside=outside): b"evil!\n" for p in paths}
    toml = register(tmp_path, "evil", files)
    with pytest.raises(DatasetError) as err:
        read_spec(toml)
    msg = str(err.value)
    assert "\n" not in msg and str(toml) in msg and "refused, not rewritten" in msg


@pytest.mark.parametrize("name", ["LICENSE.txt", ".lock", f"{TEMP_PREFIX}0123456789abcdef"])
def test_a_file_named_like_the_fetchers_own_files_is_refused(tmp_path, name):
    toml = register(tmp_path, "clash", {f"d/{name}": b"x", "d/y.bin": b"y"})
    with pytest.raises(DatasetError, match=f"would be stored as '{name}', a name sdtg.datasets uses itself"):
        read_spec(toml)


def test_common_folder_is_cut_by_parts_so_local_names_stay_below_the_folder(tmp_path):
    toml = register(tmp_path, "ok", {"a/b/x.bin": b"1", "a/bc/y.bin": b"2", "a/b/z/w.bin": b"3"})
    spec = read_spec(toml)
    # common folder "a" (not the string prefix "a/b"): every local name keeps its own sub-folder
    assert sorted(spec.files) == ["b/x.bin", "b/z/w.bin", "bc/y.bin"]
    assert {p for p, _ in spec.files.values()} == {"a/b/x.bin", "a/bc/y.bin", "a/b/z/w.bin"}


def test_the_audits_traversal_through_the_command_line_writes_nothing_outside(tmp_path, serve):
    outside = tmp_path / "outside"
    evil = f"a//{outside.as_posix().lstrip('/')}/evil.txt"
    server = serve(files_handler({evil: b"evil!\n", "a/other.txt": b"ok\n"}))
    reg = tmp_path / "reg"
    reg.mkdir()
    toml = register(reg, "evil", {evil: b"evil!\n", "a/other.txt": b"ok\n"})
    proc = subprocess.run([sys.executable, "-m", "sdtg.datasets", "--registry", str(toml), "fetch", "evil",
                           "--dest", str(tmp_path / "cache"), "--base-url", server.url],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(REPO_ROOT)})
    assert proc.returncode == 1 and proc.stderr.startswith(f"error: {toml}: file path ")
    assert not outside.exists() and server.requests == []


def test_a_link_in_the_data_folder_is_never_written_through(tmp_path, serve):
    data = {"d/sub/x.bin": os.urandom(200), "d/y.bin": os.urandom(100)}
    server = serve(files_handler(data))
    spec = read_spec(register(tmp_path, "links", data))
    folder = tmp_path / "cache" / "links"
    outside = tmp_path / "outside"
    outside.mkdir()
    folder.mkdir(parents=True)
    (folder / "sub").symlink_to(outside)                     # a planted folder link
    with pytest.raises(DatasetError, match=r"links/sub is a symbolic link or not a folder: refusing"):
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)
    assert list(outside.iterdir()) == []
    # a planted link at a file's own name is replaced, its target left alone
    (folder / "sub").unlink()
    victim = outside / "victim"
    victim.write_bytes(b"precious")
    (folder / "y.bin").symlink_to(victim)
    assert fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True) == folder
    assert victim.read_bytes() == b"precious"
    assert not (folder / "y.bin").is_symlink() and (folder / "y.bin").read_bytes() == data["d/y.bin"]
    assert (folder / "sub" / "x.bin").read_bytes() == data["d/sub/x.bin"]


def test_a_planted_lock_or_licence_temp_link_is_not_followed(tmp_path, serve):
    server = serve(files_handler(DATA))
    spec = read_spec(register(tmp_path, "plant", DATA))
    folder = tmp_path / "cache" / "plant"
    folder.mkdir(parents=True)
    target = tmp_path / "outside" / "target"
    target.parent.mkdir()
    (folder / ".lock").symlink_to(target)
    with pytest.raises(DatasetError, match=r"plant/\.lock is a symbolic link: refusing"):
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)
    assert not target.exists()
    (folder / ".lock").unlink()
    # the licence's temporary name was `.LICENSE.txt.<pid>`, predictable: a link there must not be written
    (folder / f".{'LICENSE.txt'}.{os.getpid()}").symlink_to(target)
    fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)
    assert not target.exists()
    assert "CC0" in (folder / "LICENSE.txt").read_text() and not (folder / "LICENSE.txt").is_symlink()


def test_cleanup_removes_only_the_fetchers_own_leftovers_and_files_get_normal_modes(tmp_path, serve):
    server = serve(files_handler(DATA))
    spec = read_spec(register(tmp_path, "mine", DATA))
    folder = tmp_path / "cache" / "mine"
    folder.mkdir(parents=True)
    for keep in ("tmp_user_notes.txt", "tmpdir.csv"):
        (folder / keep).write_text("the user's")
    leftover = folder / f"{TEMP_PREFIX}0123456789abcdef"     # a killed fetch's partial download
    leftover.write_bytes(b"partial")
    old = os.umask(0o022)
    try:
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)
    finally:
        os.umask(old)
    assert (folder / "tmp_user_notes.txt").read_text() == "the user's" and (folder / "tmpdir.csv").exists()
    assert not leftover.exists()
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        ["x.bin", "y.bin", "LICENSE.txt", ".lock", "tmp_user_notes.txt", "tmpdir.csv"])
    for name in ("x.bin", "y.bin", "LICENSE.txt"):
        assert (folder / name).stat().st_mode & 0o777 == 0o644, name


# -- 6. bounded fetches ---------------------------------------------------------------------------------------

def endless(announce: bool):
    """A response far larger than any registered file: 300 MB announced, or unannounced and endless."""
    def respond(h):
        h.send_response(200)
        if announce:
            h.send_header("Content-Length", str(300 * 10**6))
        h.end_headers()
        block = b"\0" * 65536
        for _ in range(300 * 10**6 // len(block)):
            h.send(block)
    return respond


@pytest.mark.parametrize("announce", [True, False])
def test_a_response_larger_than_the_registered_size_is_cut_off_early(tmp_path, serve, announce):
    server = serve(endless(announce))
    spec = read_spec(register(tmp_path, "six", {"d/six.bin": b"6bytes"}, sizes=True))
    assert file_limit(spec, "six.bin") == 6 + SIZE_MARGIN_BYTES
    t0 = time.monotonic()
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)
    msg = str(err.value)
    assert "\n" not in msg and "refused, not stored" in msg and len(server.requests) == 1
    assert ("announces 300000000 bytes" if announce else f"larger than {6 + SIZE_MARGIN_BYTES} bytes") in msg
    time.sleep(0.2)
    # far less than the 300 MB was sent (socket buffers at most), quickly, and nothing was kept
    assert server.sent[0] < 20 * 2**20 and time.monotonic() - t0 < 10
    assert sorted(p.name for p in (tmp_path / "cache" / "six").iterdir()) == [".lock"]


def test_a_file_without_a_size_is_bounded_by_max_file_bytes(tmp_path, serve):
    server = serve(endless(False))
    spec = read_spec(register(tmp_path, "nosize", {"d/f.bin": b"data"}, extra="max_file_bytes = 100000"))
    assert file_limit(spec, "f.bin") == 100000
    with pytest.raises(DatasetError, match=r"is larger than 100000 bytes: cut off, not stored"):
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True)


def trickle(h):
    """1 byte every 0.4 s (the audit's server sent one every 5 s): never a stall, never done in time."""
    h.send_response(200)
    h.send_header("Content-Length", "100")
    h.end_headers()
    for _ in range(100):
        h.send(b"x")
        time.sleep(0.4)


def test_a_trickling_server_is_stopped_after_one_stall_timeout_by_the_rate_floor(tmp_path, serve):
    server = serve(trickle)
    spec = read_spec(register(tmp_path, "trickle", {"d/f.bin": b"x" * 100}, sizes=True))
    t0 = time.monotonic()
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True, stall_timeout=1)
    elapsed = time.monotonic() - t0
    assert "below the 1000 bytes/s floor" in str(err.value) and "try again" in str(err.value)
    assert 1 <= elapsed < 1 + 0.4 + 1.5 and len(server.requests) == 1      # not retried: a refusal


def test_a_trickling_server_is_stopped_at_the_time_limit(tmp_path, serve):
    server = serve(trickle)
    spec = read_spec(register(tmp_path, "slow", {"d/f.bin": b"x" * 100}, sizes=True))
    t0 = time.monotonic()
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True, time_limit=2, stall_timeout=1,
              min_rate=0)
    elapsed = time.monotonic() - t0
    assert "still arriving at the time limit" in str(err.value) and "may take 2 s" in str(err.value)
    assert 2 <= elapsed < 2 + 1 + 1.5            # the limit, plus at most one stall timeout and slack
    # the lock was released: another fetch takes it at once
    folder = tmp_path / "cache" / "slow"
    with open(folder / ".lock") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)


def test_a_stalled_server_and_a_held_lock_are_bounded(tmp_path, serve):
    def stall(h):
        h.send_response(200)
        h.send_header("Content-Length", "100")
        h.end_headers()
        h.send(b"x" * 10)
        time.sleep(6)
    server = serve(stall)
    spec = read_spec(register(tmp_path, "stall", {"d/f.bin": b"x" * 100}))
    t0 = time.monotonic()
    with pytest.raises(DatasetError, match=r"f\.bin stalled: no data for 0\.5 s; 1 of 1 files not in .*; try again"):
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True, retries=0, stall_timeout=0.5)
    assert time.monotonic() - t0 < 3
    # another process holding the lock: this fetch gives up at its time limit instead of waiting forever
    with open(tmp_path / "cache" / "stall" / ".lock") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        t0 = time.monotonic()
        with pytest.raises(DatasetError, match=r"another process holds .*stall/\.lock"):
            fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True, time_limit=1)
        assert 1 <= time.monotonic() - t0 < 3


def test_a_checksum_mismatch_costs_one_request_and_a_network_error_is_retried(tmp_path, serve):
    wrong = serve(files_handler({"d/x.bin": b"not the registered bytes", "d/y.bin": DATA["d/y.bin"]}))
    spec = read_spec(register(tmp_path, "mm", DATA))
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", base_url=wrong.url, quiet=True, retries=2)
    assert f"has sha256 {sha(b'not the registered bytes')}" in str(err.value)
    assert wrong.requests == ["/d/x.bin"]                       # once, not 1 + retries
    calls = []

    def flaky(h):                                     # 503 first, then the file
        calls.append(h.path)
        if len(calls) == 1:
            h.send_response(503)
            h.send_header("Content-Length", "0")
            h.end_headers()
        else:
            files_handler(DATA)(h)
    ok = serve(flaky)
    assert fetch(spec, dest=tmp_path / "cache", base_url=ok.url, quiet=True, retries=1) == tmp_path / "cache" / "mm"
    assert calls == ["/d/x.bin", "/d/x.bin", "/d/y.bin"]


@pytest.mark.parametrize("chunked", [False, True])
def test_a_truncated_body_is_reported_as_truncated(tmp_path, serve, chunked):
    def cut(h):
        h.send_response(200)
        if chunked:
            h.send_header("Transfer-Encoding", "chunked")
            h.end_headers()
            h.send(b"64\r\n" + b"x" * 40)             # a chunk of 0x64 = 100 bytes, 40 sent
        else:
            h.send_header("Content-Length", "100")
            h.end_headers()
            h.send(b"x" * 40)
        h.wfile.flush()
        h.connection.shutdown(socket.SHUT_RDWR)
    server = serve(cut)
    spec = read_spec(register(tmp_path, "cut", {"d/f.bin": b"x" * 100}))
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", base_url=server.url, quiet=True, retries=0)
    msg = str(err.value)
    assert "f.bin was truncated" in msg and "unreachable" not in msg and "Error" not in msg
    if not chunked:
        assert "after 40 of 100 bytes" in msg


# -- 5. mirrors: a local folder (three layouts) and file:// work offline; other schemes are refused ----------

def test_a_local_folder_or_file_url_is_a_mirror_in_any_of_three_layouts(tmp_path):
    spec = read_spec(register(tmp_path, "local", DATA))
    layouts = {"registry": {p: b for p, b in DATA.items()},
               "flat": {Path(p).name: b for p, b in DATA.items()},
               "root": {f"local/{Path(p).name}": b for p, b in DATA.items()}}
    for i, (layout, files) in enumerate(layouts.items()):
        mirror = tmp_path / "served" / layout
        for p, b in files.items():
            (mirror / p).parent.mkdir(parents=True, exist_ok=True)
            (mirror / p).write_bytes(b)
        for j, base in enumerate((str(mirror), mirror.as_uri() + "/")):
            dest = tmp_path / f"cache{i}{j}"
            folder = fetch(spec, dest=dest, base_url=base, quiet=True)
            assert {n: (folder / n).read_bytes() for n in spec.files} == \
                {"x.bin": DATA["d/x.bin"], "y.bin": DATA["d/y.bin"]}, (layout, base)
            assert f"fetched from {mirror}" in (folder / "LICENSE.txt").read_text()
    (tmp_path / "served" / "flat" / "y.bin").unlink()
    with pytest.raises(DatasetError, match=r"y\.bin is not in the mirror folder .*flat \(looked for d/y\.bin, "
                                           r"local/y\.bin, y\.bin\); 1 of 2 files not in"):
        fetch(spec, dest=tmp_path / "cache9", base_url=str(tmp_path / "served" / "flat"), quiet=True)


def test_a_flat_folder_mirror_offline_names_every_missing_and_wrong_file_and_keeps_the_good_ones(tmp_path,
                                                                                                 monkeypatch):
    from sdtg.datasets import transfer

    def no_network(*a, **k):
        raise AssertionError("a folder mirror made a network request")

    monkeypatch.setattr(transfer, "from_http", no_network)
    files = {f"takes/v1/walk_{i}.bvh": os.urandom(500 + 100 * i) for i in range(4)}
    spec = read_spec(register(tmp_path, "walks", files, sizes=True))
    flat = tmp_path / "served" / "my walks"               # one folder, by file name, a space in its path
    flat.mkdir(parents=True)
    data = {Path(p).name: b for p, b in files.items()}
    for name, b in data.items():
        (flat / name).write_bytes(b)
    (flat / "walk_1.bvh").unlink()                                    # missing
    (flat / "walk_2.bvh").write_bytes(bytes(len(data["walk_2.bvh"])))  # same size, another checksum
    (flat / "walk_3.bvh").write_bytes(data["walk_3.bvh"] + b"\n")      # one byte more
    monkeypatch.setenv("SDTG_DATA_MIRROR", flat.as_uri())           # file:///.../my%20walks
    dest = tmp_path / "cache"
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=dest, quiet=True)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("cannot fetch data set walks: 1 file is not in the mirror folder "
                                               f"{flat} (looked for each as takes/v1/<file>, walks/<file>, <file>): "
                                               "walk_1.bvh; 2 files have another size or checksum")
    assert f"{flat / 'walk_2.bvh'} (sha256 {sha(bytes(len(data['walk_2.bvh'])))[:12]}..., not " \
           f"{sha(data['walk_2.bvh'])[:12]}...)" in msg
    assert f"{flat / 'walk_3.bvh'} ({len(data['walk_3.bvh']) + 1} bytes, not {len(data['walk_3.bvh'])})" in msg
    assert f"3 of 4 files not in {dest / 'walks'} (the other 1 verified and stored)" in msg
    # the good file is stored (verified), the wrong ones are not, no temporary file is left
    assert sorted(p.name for p in (dest / "walks").iterdir() if not p.name.startswith(".")) == ["walk_0.bvh"]
    assert (dest / "walks" / "walk_0.bvh").read_bytes() == data["walk_0.bvh"]
    # put the right files there: the next fetch copies only the three, offline, and verifies every one
    for name in ("walk_1.bvh", "walk_2.bvh", "walk_3.bvh"):
        (flat / name).write_bytes(data[name])
    folder = fetch(spec, dest=dest, quiet=True)
    assert {n: (folder / n).read_bytes() for n in spec.files} == data
    assert f"fetched from {flat}" in (folder / "LICENSE.txt").read_text()


@pytest.mark.parametrize("url", ["ftp://127.0.0.1/pub/", "s3://bucket/data/", "file://otherhost/data/"])
def test_an_unsupported_mirror_is_refused_in_one_line_naming_the_variable(tmp_path, monkeypatch, url):
    spec = read_spec(register(tmp_path, "scheme", DATA))
    monkeypatch.setenv("SDTG_DATA_MIRROR", url)
    with pytest.raises(DatasetError) as err:
        fetch(spec, dest=tmp_path / "cache", quiet=True)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"$SDTG_DATA_MIRROR = {url}: ")
    assert "expected an http:// or https:// URL, a file:// URL or a local folder" in msg
    with pytest.raises(DatasetError, match=r"^base_url \(--base-url\) = "):
        fetch(spec, dest=tmp_path / "cache", base_url=url, quiet=True)
    # a registry file's own base_url must be http(s): only the user points a fetch at a local folder
    with pytest.raises(DatasetError, match=r"must be an http:// or https:// URL \(a local folder"):
        read_spec(register(tmp_path, "scheme2", DATA, base_url=url))
    with pytest.raises(DatasetError, match=r"no such folder"):
        fetch(spec, dest=tmp_path / "cache", base_url=str(tmp_path / "nowhere"), quiet=True)


# -- 4. a mirror's credentials are sent, and shown nowhere ---------------------------------------------------

@pytest.mark.parametrize("user,password", [("alice", "S3cret-Mirror"), ("", "T0ken-Only"),
                                           ("bob", "p%40ss%2Fw%20rd%27Q")])
def test_mirror_credentials_reach_the_server_only(tmp_path, serve, monkeypatch, capsys, user, password):
    from urllib.parse import unquote

    good = serve(files_handler(DATA))
    host = good.url.split("//", 1)[1]
    monkeypatch.setenv("SDTG_DATA_MIRROR", f"http://{user}:{password}@{host}")
    spec = read_spec(register(tmp_path, "cred", DATA))
    folder = fetch(spec, dest=tmp_path / "cache", quiet=False)
    expected = "Basic " + base64.b64encode(f"{user}:{unquote(password)}".encode()).decode()
    assert [h.get("Authorization") for h in good.headers] == [expected] * 2
    secrets = {password, unquote(password)}
    licence = (folder / "LICENSE.txt").read_text()
    assert f"fetched from {good.url}" in licence
    shown = licence + capsys.readouterr().err
    # errors: the server refusing, a port nobody listens on, a truncation
    for base in (good.url + "missing/", "http://127.0.0.1:9/"):
        monkeypatch.setenv("SDTG_DATA_MIRROR", base.replace("//", f"//{user}:{password}@", 1))
        with pytest.raises(DatasetError) as err:
            fetch(spec, dest=tmp_path / "other", quiet=False, retries=0)
        shown += str(err.value) + capsys.readouterr().err
    proc = subprocess.run([sys.executable, "-m", "sdtg.datasets", "--registry", str(tmp_path / "cred.toml"),
                           "fetch", "cred", "--dest", str(tmp_path / "cli"), "--retries", "0"],
                          capture_output=True, text=True, timeout=120,
                          env={**os.environ, "PYTHONPATH": str(REPO_ROOT),
                               "SDTG_DATA_MIRROR": f"http://{user}:{password}@127.0.0.1:9/"})
    assert proc.returncode == 1 and "127.0.0.1:9 is unreachable" in proc.stderr
    shown += proc.stdout + proc.stderr
    for secret in secrets:
        assert secret not in shown
        for path in (p for p in (tmp_path / "cache").rglob("*") if p.is_file()):
            assert secret.encode() not in path.read_bytes()


def test_credentials_are_not_sent_after_a_redirect(tmp_path, serve):
    other = serve(files_handler(DATA))

    def redirect(h):
        h.send_response(302)
        h.send_header("Location", other.url + h.path.lstrip("/"))
        h.send_header("Content-Length", "0")
        h.end_headers()
    first = serve(redirect)
    spec = read_spec(register(tmp_path, "redir", DATA))
    fetch(spec, dest=tmp_path / "cache", base_url=first.url.replace("//", "//alice:S3cret@"), quiet=True)
    assert [h.get("Authorization") is not None for h in first.headers] == [True, True]
    assert [h.get("Authorization") for h in other.headers] == [None, None]


def test_public_url_keeps_host_and_path_and_drops_every_credential():
    assert public_url("http://alice:pw@host:8080/a/b/") == "http://***@host:8080/a/b/"
    assert public_url("https://:tok@host/") == "https://***@host/"
    assert public_url("http://alice:pa/ss@host/x/") == "http://***@host/x/"         # an unescaped '/'
    assert public_url("https://host/x/?token=abc#frag") == "https://host/x/"
    assert public_url("/local/folder") == "/local/folder"
    assert registry()                                             # the packaged registry still reads


def test_a_registry_reads_only_files_beside_it_and_prints_no_terminal_escapes(tmp_path):
    (tmp_path / "sub").mkdir()
    secret = tmp_path / "private.txt"
    secret.write_text("not a checksum line\n")
    toml = tmp_path / "sub" / "peek.toml"
    for ref in ("../private.txt", str(secret)):
        toml.write_text(f'name = "peek"\nbase_url = "https://x/"\nchecksums = {json.dumps(ref)}\n{LICENCE}')
        with pytest.raises(DatasetError) as err:
            read_spec(toml)
        assert "not a checksum line" not in str(err.value)
    toml = register(tmp_path, "ansi", DATA)
    toml.write_text(toml.read_text().replace('name = "CC0"', 'name = "CC0\\u001b[2J"'))
    with pytest.raises(DatasetError, match=r"license\.name has a control character"):
        read_spec(toml)
