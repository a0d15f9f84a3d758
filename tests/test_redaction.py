"""No credential reaches any sink (issue 22, items 3 and 11).

The unit cases check :func:`experiments.redact.redact` on every form a tracking URI's secret takes
(user:password, a token alone, a bare token user, query parameters, passwords with quotes,
spaces, ``/`` and ``@``, percent-encoded or not) and in every spelling a sink gives it (Hydra's
escapes, YAML's doubled quotes, a line folded by YAML). The end-to-end case runs real jobs
(``python -m experiments.run -m``) against a local ``mlflow server`` with each form as the
tracking URI, then reads every file the jobs and the server wrote (Hydra's files, the run log,
the server's database and artifact store) and the captured output, for the secret in any
encoding.
"""
from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from urllib.parse import quote, unquote

import pytest

from experiments import redact as R
from support.mlflow_server import running_mlflow_server

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
TINY = ["structure=diag", "hmm.n_states=2", "hmm.n_mix=1", "hmm.n_iter=2", "data.n_frames=80",
        "synthesis.n_cycles=1", "synthesis.thetas=[0.25,0.75]", "artifacts.model=false", "artifacts.bvh=false",
        "artifacts.plots=false"]


def spellings(secret: str) -> set[str]:
    """The secret as a sink could hold it: raw, percent-encoded, decoded."""
    return {s for s in (secret, quote(secret, safe=""), quote(secret), unquote(secret)) if s}


# -- the patterns -------------------------------------------------------------------------------------

@pytest.mark.parametrize("text,secret", [
    ("tracking.uri=http://alice:S3cret-Pw@host:5000/x", "S3cret-Pw"),
    ("http://:T0KEN-abc@host:5000", "T0KEN-abc"),                              # a token alone
    ("View run x at: http://:T0KEN-abc@127.0.0.1:5000/#/experiments/1/runs/2", "T0KEN-abc"),
    ("https://Bare-T0ken@host/api", "Bare-T0ken"),                            # a bare token user
    ("http://alice:p@ss:w0rd@host:5000/x", "p@ss:w0rd"),                      # '@' and ':' in the password
    ("http://alice:Pa'ss\"Q@host", "Pa'ss\"Q"),                               # quotes
    ("http://alice:Pa/ss-w@host:5000", "Pa/ss-w"),                            # an unescaped '/'
    ("http://alice:Pa%20ss%2Fw%27d@host", "Pa%20ss%2Fw%27d"),                 # percent-encoded
    ("#0 : tracking.uri=http\\://alice\\:S3cret-Pw@127.0.0.1\\:5000", "S3cret-Pw"),   # Hydra's escapes
    ("#0 : tracking.uri=http\\://alice\\:Pa\\ ss@host", "Pa\\ ss"),
    ("uri: 'http://alice:Pa''ss@host'", "Pa''ss"),                             # YAML's doubled quote
    ("http://host/?password=Qu3ry-Pw&x=1", "Qu3ry-Pw"),
    ("http://host/x?TOKEN=Qu3ry-Tok#frag", "Qu3ry-Tok"),
    ("https://host/?access_token=AT-123&api_key=AK-456", "AT-123"),
    ("https://host/?access_token=AT-123&api_key=AK-456", "AK-456"),
    ("https://host/?Key=K-789;Secret=S-012", "K-789"),
    ("https://host/?Key=K-789;Secret=S-012", "S-012"),
    ("s3://b/o?X-Amz-Signature=SIG-345&X-Amz-Credential=CRED-678", "SIG-345"),
    ("postgresql+psycopg://mlflow:Pg-Pass@127.0.0.1:5432/db?sslmode=require", "Pg-Pass"),
    ("a http://a:Pw-One@h1,http://b:Pw-Two@h2 b", "Pw-One"),                 # a sweep's list: each hidden
    ("a http://a:Pw-One@h1,http://b:Pw-Two@h2 b", "Pw-Two"),
])
def test_every_form_of_a_url_secret_is_masked(text, secret):
    clean = R.redact(text)
    assert secret not in clean and "***" in clean
    assert R.redact(clean) == clean                       # stable: masking twice changes nothing


def test_what_is_not_a_secret_is_left_alone():
    for clean in ("sqlite:////abs/mlflow.db", "mail me at a@b.org", "http://host:5000/path?q=a@b",
                  "http://host:5000/x a@b", "https://host/?page=2&sort=name", "tracking.uri=http://host:5000"):
        assert R.redact(clean) == clean
    # the host, the user and the rest of the URL stay readable
    assert R.redact("http://alice:pw@host:5000/a?x=1&token=t") == "http://alice:***@host:5000/a?x=1&token=***"
    assert R.redact("http://:tok@host/") == "http://:***@host/"
    assert R.redact("x http://a:p/w1@h1,http://b:p/w2@h2") == "x http://a:***@h1,http://b:***@h2"


def test_a_registered_secret_is_masked_in_any_spelling():
    secret = "Sp ace/Sl'ash\"Q9"
    R.register_secrets(f'"http://alice:{secret}@127.0.0.1:5000"')
    lower_hex = re.sub(r"%[0-9A-F]{2}", lambda m: m.group(0).lower(), quote(secret, safe=""))
    for form in (secret, quote(secret, safe=""), lower_hex,
                 secret.replace("'", "''"),                          # YAML single-quoted
                 secret.replace(" ", "\\ ").replace('"', '\\"'),     # Hydra's / Python's escapes
                 secret.replace(" ", "\n    "),                      # folded over a YAML line
                 "Sp ace"):                                          # a URL parser's piece ("Host 'alice:Sp ace'")
        assert "***" in R.redact(f"before {form} after"), form
        assert form not in R.redact(f"before {form} after")
    assert R.redact("an ordinary line") == "an ordinary line"
    # query values of a registered URL, and a token too short to mask everywhere (the patterns still apply)
    R.register_secrets("http://127.0.0.1:5000/?token=Regd-Query-Tok&k=1")
    assert R.redact("token is Regd-Query-Tok") == "token is ***"
    R.register_secrets("http://:abc@host")
    assert R.redact("abc http://:abc@host") == "abc http://:***@host"


def test_the_stream_and_the_log_records_are_redacted_whole(capsys, tmp_path):
    import io

    out = io.StringIO()
    stream = R.RedactingStream(out)
    for piece in ("View run at: http://alice:Pie", "ce-Pw@host/#/x", "\n"):       # written in pieces
        stream.write(piece)
    stream.write("no newline http://:Tail-Tok@host")
    stream.flush()
    assert out.getvalue() == "View run at: http://alice:***@host/#/x\nno newline http://:***@host"
    R.install_log_redaction()
    log = logging.getLogger("sdtg-test-redact")
    handler = logging.FileHandler(tmp_path / "run.log")
    log.addHandler(handler)
    try:
        log.warning("tracking %s", "http://bob:L0g-Pass@host")
        try:
            raise RuntimeError("cannot reach http://:Tb-Tok3n@host")
        except RuntimeError:
            log.exception("crashed")
    finally:
        log.removeHandler(handler)
        handler.close()
    text = (tmp_path / "run.log").read_text()
    assert "bob:***@host" in text and "http://:***@host" in text and "RuntimeError" in text
    assert "L0g-Pass" not in text and "Tb-Tok3n" not in text


def test_every_write_through_the_store_is_redacted(tmp_path):
    from experiments.tracking import Store

    secret = "St0re-Secret"
    uri = f"http://alice:{secret}@host:5000"
    store = Store(f"sqlite:///{tmp_path}/mlflow.db", "redact", str(tmp_path / "art"))
    job = store.start_job("n", {"tracking.uri": uri}, {"sdtg.overrides": f"tracking.uri={uri}"}, None)
    job.set_tags({"sdtg.error": f"ConnectionError: {uri}"})
    job.log_text(f"uri: {uri}\n", "config.yaml")
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "failed_step.txt").write_text(f"Traceback: cannot reach {uri}\n")
    (folder / "numbers.bin").write_bytes(b"\x00\x01")
    job.log_artifacts(folder)
    store.client.set_tag(job.run_id, "direct", uri)
    job.end("FINISHED")
    run = store.client.get_run(job.run_id)
    assert run.data.params["tracking.uri"] == "http://alice:***@host:5000"
    assert run.data.tags["sdtg.overrides"] == "tracking.uri=http://alice:***@host:5000"
    assert run.data.tags["sdtg.error"] == "ConnectionError: http://alice:***@host:5000"
    assert run.data.tags["direct"] == "http://alice:***@host:5000"
    names = sorted(a.path for a in store.client.list_artifacts(job.run_id))
    assert names == ["config.yaml", "failed_step.txt", "numbers.bin"]
    for path in (tmp_path / "art").rglob("*"):
        if path.is_file():
            assert secret.encode() not in path.read_bytes(), path
    assert (folder / "failed_step.txt").read_text().count(secret) == 1      # the job's own file untouched
    assert secret.encode() not in (tmp_path / "mlflow.db").read_bytes()


# -- item 11: a file store is refused before MLflow is touched -------------------------------------------------

@pytest.mark.parametrize("uri", ["file:///tmp/mlruns", "file:./mlruns", "./mlruns", "/abs/mlruns"])
def test_a_file_store_is_refused_in_one_line(tmp_path, uri):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    env.pop("SDTG_TRACKING_URI", None)
    done = subprocess.run([PY, "-X", "importtime", "-m", "experiments.run", *TINY, f"tracking.uri={uri}",
                           f"hydra.run.dir={tmp_path}/out"], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=300)
    other = [ln for ln in done.stderr.splitlines() if not ln.startswith("import time:")]
    assert done.returncode == 2
    assert other == [f"config error: tracking.uri = {uri}: a file:// or plain-path tracking store (MLflow's file "
                     "store) is not supported; use sqlite:////abs/path/mlflow.db (one SQLite file) or an http:// "
                     "tracking server (tracking=server tracking.uri=http://host:5000)"]
    assert "mlflow" not in {ln.rsplit("|", 1)[1].strip() for ln in done.stderr.splitlines()
                            if ln.startswith("import time:")}
    assert not (tmp_path / "mlruns").exists()


# -- end to end: real jobs, every sink ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mlflow_server(tmp_path_factory):
    """A local ``mlflow server`` (SQLite behind it); its folder holds its database and artifacts."""
    folder = tmp_path_factory.mktemp("server")
    with running_mlflow_server(folder) as port:
        yield port, folder


#: name -> (the tracking.uri override as typed, the secrets in it, whether MLflow can use it, from env).
#: The query and raw odd-character forms cannot reach the server (MLflow appends its API path after the
#: query; an unescaped space or '/' breaks the host) -- their jobs fail, and the failure's every trace
#: is checked too.
FORMS = {
    "user:password": ("tracking.uri=http://alice:Us3r-Pass-1@{host}", ["Us3r-Pass-1"], True, False),
    "token only": ("tracking.uri=http://:T0ken-Only-2@{host}", ["T0ken-Only-2"], True, False),
    "token from the environment": ("", ["Env-T0ken-3"], True, True),
    "query": ('tracking.uri="http://{host}/?Password=Qu3ry-Pass-4&access_token=Qu3ry-Tok-5"',
              ["Qu3ry-Pass-4", "Qu3ry-Tok-5"], False, False),
    "odd, percent-encoded": ("tracking.uri=http://alice:Odd%20P%27w%22d%2F%40x6@{host}", ["Odd%20P%27w%22d%2F%40x6"],
                             True, False),
    "odd, raw": ("tracking.uri=\"http://alice:Raw Pa'ss/w7@{host}\"", ["Raw Pa'ss/w7"], False, False),
}


def _job(name: str, multirun: bool, port: int, tmp: Path) -> subprocess.CompletedProcess:
    """One sweep of one job (``-m``), or one single run (tracking through the second process), with form
    ``name`` as the tracking URI."""
    override, secrets, _, from_env = FORMS[name]
    host = f"127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1")
    env.pop("SDTG_TRACKING_URI", None)
    if from_env:
        env["SDTG_TRACKING_URI"] = f"http://:{secrets[0]}@{host}"
    args = [*TINY, "tracking=server", f"tracking.experiment=e2e-{list(FORMS).index(name)}",
            f"hydra.sweep.dir={tmp}/sweep", f"hydra.run.dir={tmp}/single",
            *([override.format(host=host)] if override else [])]
    # a single run tracks through the second process (forced: `auto` takes it only on a free core), a sweep's
    # jobs in their own process: both paths to every sink
    args = ["-m", *args, "hmm.seed=1"] if multirun else [*args, "tracking.process=sidecar"]
    return subprocess.run([PY, "-m", "experiments.run", *args], cwd=tmp, env=env, capture_output=True, text=True,
                          timeout=600)


@pytest.mark.slow
def test_no_form_of_a_tracking_secret_reaches_any_sink(tmp_path, mlflow_server):
    port, server_dir = mlflow_server
    cases = [(name, multirun) for name in FORMS for multirun in (True, False)]
    folders = {case: tmp_path / f"form{i}" for i, case in enumerate(cases)}
    for f in folders.values():
        f.mkdir()
    with ThreadPoolExecutor(max_workers=3) as pool:
        done = dict(zip(cases, pool.map(lambda c: _job(*c, port, folders[c]), cases)))
    from mlflow.tracking import MlflowClient

    client = MlflowClient(tracking_uri=f"http://127.0.0.1:{port}")
    for (name, multirun), proc in done.items():
        _, secrets, works, _ = FORMS[name]
        folder = folders[name, multirun]
        if works:        # the sinks were really exercised: the runs finished, on the server
            assert proc.returncode == 0, (name, multirun, proc.stderr[-3000:])
            assert "View run" in proc.stdout + proc.stderr
        else:
            assert proc.returncode != 0, (name, multirun)
        written = [p for p in folder.rglob("*") if p.is_file()]
        assert any(p.parent.name == ".hydra" for p in written)
        assert any(p.name == "multirun.yaml" for p in written) == multirun
        texts = {"output": proc.stdout + proc.stderr,
                 **{str(p): p.read_bytes().decode("utf-8", "replace") for p in written}}
        for secret in secrets:
            for form in spellings(secret):
                for where, text in texts.items():
                    assert form not in text, (name, multirun, form, where)
    for name, (_, _, works, _) in FORMS.items():
        if works:        # a single run, a sweep's parent and its job, each with its config.yaml
            runs = client.search_runs([client.get_experiment_by_name(f"e2e-{list(FORMS).index(name)}").experiment_id])
            assert sorted(r.data.tags.get("sdtg.role", "") for r in runs) == ["job", "single", "sweep"], name
            assert all(r.info.status == "FINISHED" for r in runs)
            for r in runs:
                if r.data.tags["sdtg.role"] != "sweep":
                    assert "config.yaml" in {a.path for a in client.list_artifacts(r.info.run_id)}
    # the server's store: every tag, param and artifact the jobs logged (its access log is the server's own)
    stored = [p for p in server_dir.rglob("*") if p.is_file() and p.name != "server.log"]
    assert any(p.name == "server.db" for p in stored) and any("config.yaml" == p.name for p in stored)
    blob = b"".join(p.read_bytes() for p in stored)
    for _, secrets, _, _ in FORMS.values():
        for secret in secrets:
            for form in spellings(secret):
                assert form.encode() not in blob, form


def test_the_redacting_client_survives_pickling(tmp_path):
    # a sweep's callback holds a Store, which the launcher pickles for its workers
    import pickle

    from experiments.tracking import Store

    store = Store(f"sqlite:///{tmp_path}/mlflow.db", "pickle", str(tmp_path / "art"))
    again = pickle.loads(pickle.dumps(store))
    job = again.start_job("n", {"uri": "http://bob:Pickled-Pw@h"}, {}, None)
    assert again.client.get_run(job.run_id).data.params == {"uri": "http://bob:***@h"}
