"""Credentials out of everything the project writes: one function, :func:`redact`, that every sink uses.

A tracking URI (or any URL the project handles) may carry a secret: ``http://user:password@host``,
a token alone (``http://:TOKEN@host``, ``https://TOKEN@host``), or a query parameter
(``?password=``, ``?token=``, ``access_token``, ``api_key``, ``key``, ``secret``, ``sig`` ...,
any case).  MLflow needs it to connect; nothing that is stored or printed keeps it.  The sinks,
and how each reaches :func:`redact`:

- the terminal (MLflow prints "View run ... at: <tracking URI>/#/..." to stdout; Python and
  Hydra print tracebacks to stderr): :func:`install_stream_redaction` wraps ``sys.stdout`` and
  ``sys.stderr`` (line-buffered, so a URL written in pieces is redacted whole);
- log lines, Hydra's included (its launchers log each job's overrides), and the tracebacks
  attached to them: :func:`install_log_redaction` (a record factory);
- MLflow tags, params, run names, text and artifact files (the ``sdtg.overrides`` tag, the
  ``config.yaml`` artifact, ``multirun.yaml``, ``error.txt``): :func:`redacting_client`
  wraps the :class:`~mlflow.tracking.MlflowClient` that :class:`experiments.tracking.Store`
  writes through;
- Hydra's ``.hydra/{config,hydra,overrides}.yaml`` and ``multirun.yaml``: :func:`redact_file`;
- error messages: :mod:`experiments.validate` prints them through :func:`redact`.

Two mechanisms, both applied by :func:`redact`:

1. Patterns for any URL: the password of ``scheme://user:password@`` (the user name stays, so
   the reader still sees which account; a password may hold ``@``, quotes, an unescaped ``/``),
   a bare ``scheme://TOKEN@``, and the value of a query parameter whose name says it is secret.
   Hydra's escaped separators (``\\:``, ``\\=``, ``\\ ``) are understood.
2. Known secrets: the passwords, tokens and secret query values of every URL in the command
   line, the environment and each value :func:`register_secrets` is given (the tracking URI, a
   job's resolved config), masked wherever they appear -- raw, percent-encoded or decoded,
   backslash-escaped, with doubled quotes (YAML), with spaces folded over lines -- which is what
   catches a password with a space or a ``/`` written unescaped, that no URL pattern can
   delimit.  Secrets shorter than :data:`MIN_SECRET_CHARS` are not masked this way (they would
   mask ordinary words); the patterns still apply to them.
"""
from __future__ import annotations

import logging
import os
import re
import sys
import threading
from pathlib import Path
from urllib.parse import unquote

MASK = "***"
#: Shortest known secret masked wherever it appears (see the module docstring).
MIN_SECRET_CHARS = 5

# A scheme and its '://', with the backslashes Hydra puts before ':' when it logs an override.
_SCHEME = r"(?P<scheme>\b[A-Za-z][A-Za-z0-9+.\-]*\\?:(?:\\?/){2})"
# 1a. userinfo without '/' or whitespace (Hydra's '\ ' allowed), up to the last '@' before the host;
# 1b. else user:password whose password holds an unescaped '/' (not 'host:port/...', and not
#     running into the next URL of a comma-separated list)
_USERINFO = re.compile(_SCHEME + r"(?:(?P<info>(?:\\[^\n]|[^\s/\\])*)@"
                       r"|(?P<slashed>[^\s/@:\\]*\\?:(?!\d*(?:[/\s]|$))(?:(?!\\?:(?:\\?/){2})(?:\\[^\n]|[^\s\\]))*)@)")
# 1c. a query parameter whose name says it is secret (the value ends at '&', '#' or whitespace)
_SECRET_KEY = r"[A-Za-z0-9_.\-\[\]]*?(?:pass|pwd|token|secret|key|auth|sig|credential|session|cookie)[A-Za-z0-9_.\-\[\]]*"
# (a quote closing the value's string is left out of it: 'tracking.uri="...&token=***"')
_QUERY = re.compile(r"(?P<pre>[?&;])(?P<key>" + _SECRET_KEY + r")(?P<eq>\\?=)"
                    r"(?P<value>(?:\\[^\n]|[^&#\s\\])+?)(?=[\"']*(?:[&#\s]|$))", re.IGNORECASE)
# environment variables whose whole value is a secret
_SECRET_ENV = re.compile(r"(PASSWORD|PASSWD|TOKEN|SECRET|API_KEY|ACCESS_KEY)", re.IGNORECASE)

_known: set[str] = set()
_known_pattern: re.Pattern | None = None
_lock = threading.Lock()


def _mask_info(m: re.Match) -> str:
    info = m.group("info") if m.group("info") is not None else m.group("slashed")
    sep = re.search(r"\\?:", info)
    if sep is None:                                  # a bare user part may be a token: hidden too
        return f"{m.group('scheme')}{MASK}@"
    return f"{m.group('scheme')}{info[:sep.end()]}{MASK}@"


#: Query parameters whose name matches :data:`_SECRET_KEY` but that name no secret: MLflow UI's
#: ``viewStateShareKey`` is the key of a shared runs view (an experiment tag anyone who can read
#: the experiment reads), which the dashboard links of :mod:`experiments.dashboard` carry.
PUBLIC_QUERY_KEYS = frozenset({"viewstatesharekey"})


def _mask_query(m: re.Match) -> str:
    if m.group("key").lower() in PUBLIC_QUERY_KEYS:
        return m.group(0)
    return f"{m.group('pre')}{m.group('key')}{m.group('eq')}{MASK}"


def _percent(c: str) -> str:
    return "".join(f"%{b:02X}" for b in c.encode("utf-8"))


def _secret_pattern(secret: str) -> str:
    parts = []
    for c in secret:
        if c.isspace():
            parts.append(r"(?:[\\\s]+|%20|\+)")
            continue
        alternatives = [r"\\?" + re.escape(c)]
        if c == "'":
            alternatives.append("''")
        if not (c.isascii() and c.isalnum()):
            alternatives.append("(?i:" + re.escape(_percent(c)) + ")")
        parts.append("(?:" + "|".join(alternatives) + ")")
    return "".join(parts)


def register_secret(secret) -> None:
    """Mask ``secret`` (and its decoded form) wherever it appears, from now on (this process)."""
    global _known_pattern
    text = str(secret)
    new = {s for s in (text, unquote(text)) if len(s.strip()) >= MIN_SECRET_CHARS and s not in _known}
    if not new:
        return
    with _lock:
        _known.update(new)
        ordered = sorted(_known, key=len, reverse=True)          # the longest first
        _known_pattern = re.compile("|".join(_secret_pattern(s) for s in ordered))


def _value_secrets(value: str) -> list[str]:
    """The secrets of one URL value: password or token, and secret query values.

    ``value`` is one whole value (quotes around it allowed), so a password may hold spaces or
    an unescaped ``/``: everything between ``user:`` and the last ``@`` counts, unless what
    follows the ``:`` is a port (``host:5000/path@x`` is not a password).
    """
    text = value.strip().strip("'\"")
    m = re.match(r"^[A-Za-z][A-Za-z0-9+.\-]*\\?:\\?/\\?/", text)
    if m is None:
        return []
    rest = text[m.end():]
    out = []
    if "@" in rest:
        info = rest.rsplit("@", 1)[0]
        sep = re.search(r"\\?:", info)
        if sep is not None and not re.match(r"\d*(?:[/\s,]|$)", info[sep.end():]):
            out.append(info[sep.end():])
        elif sep is None and not re.search(r"[/\s]", info):
            out.append(info)
    for q in _QUERY.finditer(rest):
        out.append(q.group("value"))
    return out


def _url_values(text: str) -> list[str]:
    """Each URL in ``text``: from its scheme to the next one (a sweep's comma-separated list)."""
    starts = [m.start() for m in re.finditer(r"\b[A-Za-z][A-Za-z0-9+.\-]*\\?:\\?/\\?/", text)]
    return [text[a:b].rstrip(", ") for a, b in zip(starts, starts[1:] + [len(text)])]


def register_secrets(*values) -> None:
    """Register the secrets of every URL in ``values`` (strings, or nested dicts and lists of them,
    e.g. a resolved config) with :func:`register_secret`."""
    stack = list(values)
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, (list, tuple)):
            stack.extend(v)
        elif isinstance(v, str) and "/" in v:
            for url in _url_values(v):
                for secret in _value_secrets(url):
                    register_secret(secret)
                    # the pieces a URL parser makes of a password with an unescaped '/', '?', '#'
                    # or '@' (urllib3: "Host 'alice:Pa ss' contains invalid character")
                    for piece in re.split(r"[/?#@]", secret):
                        register_secret(piece)


def register_process_secrets() -> None:
    """Register the secrets of the command line and the environment (URLs in any variable, and
    the whole value of a variable named like a password or token)."""
    register_secrets(list(sys.argv))
    for name, value in os.environ.items():
        if _SECRET_ENV.search(name):
            register_secret(value)
        elif "://" in value:
            register_secrets(value)


def redact(text) -> str:
    """``text`` with every credential replaced by ``***`` (see the module docstring)."""
    out = str(text)
    if _known_pattern is not None:
        out = _known_pattern.sub(MASK, out)
    if "/" in out:
        out = _USERINFO.sub(_mask_info, out)
    if "=" in out:
        out = _QUERY.sub(_mask_query, out)
    return out


def has_credentials(text) -> bool:
    """True if ``text`` holds a credential :func:`redact` would hide."""
    return redact(text) != str(text)


def redact_file(path: Path) -> bool:
    """Rewrite a text file with its credentials redacted; True if it changed.

    A YAML file's own values are registered first (:func:`register_secrets`), so a password
    that only it holds -- Hydra's files in a job process -- is masked in every form.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError):
        return False
    if path.suffix in (".yaml", ".yml"):
        _register_yaml(text)
    clean = redact(text)
    if clean == text:
        return False
    path.write_text(clean)
    return True


def _register_yaml(text: str) -> None:
    try:
        import yaml

        doc = yaml.safe_load(text)
    except Exception:              # not YAML after all: the patterns still apply
        return
    stack = [doc]
    values = []
    while stack:
        v = stack.pop()
        if isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, str):
            # an override "key=value" (overrides.yaml): the value is what may be a URL
            values.append(v.split("=", 1)[1] if re.match(r"^[+~]*[\w./@-]+=", v) else v)
    register_secrets(values)


# -- log records -------------------------------------------------------------------------------------

_installed = False


def install_log_redaction() -> None:
    """Redact every log record of this process when it is created, its traceback included
    (idempotent).

    A record factory, not a handler filter: Hydra reconfigures handlers at each job, while the
    factory sees every record of every logger whatever handlers exist.  Also registers the
    command line's and the environment's secrets (:func:`register_process_secrets`).
    """
    global _installed
    register_process_secrets()
    if _installed:
        return
    previous = logging.getLogRecordFactory()

    def factory(*args, **kwargs):
        record = previous(*args, **kwargs)
        try:
            message = record.getMessage()
        except Exception:        # a malformed record: leave it to logging's own error report
            return record
        clean = redact(message)
        if clean != message:
            record.msg, record.args = clean, ()
        if record.exc_info and record.exc_info[0] is not None:
            import traceback

            record.exc_text = redact("".join(traceback.format_exception(*record.exc_info)).rstrip("\n"))
        if record.stack_info:
            record.stack_info = redact(record.stack_info)
        return record

    logging.setLogRecordFactory(factory)
    _installed = True


# -- the terminal ------------------------------------------------------------------------------------

class RedactingStream:
    """A text stream that redacts credentials from everything written to it (see
    :func:`install_stream_redaction`); every other attribute is the wrapped stream's.

    Text is passed on a line at a time (and on :meth:`flush`), so a URL that a caller writes
    in several pieces (``print(a, b)``) is redacted whole.
    """

    def __init__(self, stream):
        self._stream = stream
        self._pending = ""
        self._lock = threading.RLock()         # threads print too (MLflow's async logging): lines in order

    def write(self, text):
        text = str(text)
        with self._lock:
            self._pending += text
            if "\n" in self._pending:
                done, self._pending = self._pending.rsplit("\n", 1)
                self._stream.write(redact(done + "\n"))
        return len(text)

    def writelines(self, lines):
        for line in lines:
            self.write(line)

    def flush(self):
        with self._lock:
            pending, self._pending = self._pending, ""
            if pending:
                self._stream.write(redact(pending))
        return self._stream.flush()

    def __getattr__(self, name):
        stream = self.__dict__.get("_stream")
        if stream is None:
            raise AttributeError(name)
        return getattr(stream, name)


def install_stream_redaction() -> None:
    """Wrap ``sys.stdout`` and ``sys.stderr`` in :class:`RedactingStream` (idempotent); registers
    the command line's and the environment's secrets too.

    MLflow prints "View run ... at: <tracking URI>/#/..." straight to ``sys.stdout`` when a run
    ends on a server, credentials included; Hydra's log handlers bind the streams when they
    are configured, after this runs.
    """
    import atexit

    register_process_secrets()
    for name in ("stdout", "stderr"):
        stream = getattr(sys, name)
        if stream is not None and not isinstance(stream, RedactingStream):
            wrapped = RedactingStream(stream)
            setattr(sys, name, wrapped)
            atexit.register(_flush_quietly, wrapped)


def _flush_quietly(stream) -> None:
    try:
        stream.flush()
    except (OSError, ValueError):
        pass


# -- MLflow ------------------------------------------------------------------------------------------

#: Artifact files read and redacted before upload (the others are binary or numbers only).
TEXT_ARTIFACTS = (".txt", ".json", ".yaml", ".yml", ".csv", ".md", ".html", ".log")


def _redact_entity(e):
    """An MLflow ``Param`` or ``RunTag`` with its value redacted (a ``Metric`` as it is)."""
    from mlflow.entities import Param, RunTag

    if isinstance(e, RunTag):
        return RunTag(e.key, redact(e.value))
    if isinstance(e, Param):
        return Param(e.key, redact(e.value))
    return e


def _redact_tree(v):
    """A JSON-like tree with every string redacted."""
    if isinstance(v, dict):
        return {redact(k) if isinstance(k, str) else k: _redact_tree(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return type(v)(_redact_tree(x) for x in v)
    return redact(v) if isinstance(v, str) else v


class RedactingClient:
    """An :class:`~mlflow.tracking.MlflowClient` whose every write is redacted (see
    :func:`redacting_client`); reads and everything else are the wrapped client's."""

    def __init__(self, client):
        self._client = client

    def __getattr__(self, name):
        # only for what this class does not define; never for _client itself (while unpickling
        # -- a sweep's callback hands its store to the launcher -- it is not set yet)
        client = self.__dict__.get("_client")
        if client is None:
            raise AttributeError(name)
        return getattr(client, name)

    def create_run(self, experiment_id, start_time=None, tags=None, run_name=None):
        tags = None if tags is None else {k: redact(v) for k, v in tags.items()}
        return self._client.create_run(experiment_id, start_time=start_time, tags=tags,
                                       run_name=None if run_name is None else redact(run_name))

    def log_batch(self, run_id, metrics=(), params=(), tags=(), synchronous=None):
        return self._client.log_batch(run_id, metrics, [_redact_entity(p) for p in params or ()],
                                      [_redact_entity(t) for t in tags or ()], synchronous=synchronous)

    def set_tag(self, run_id, key, value, synchronous=None):
        return self._client.set_tag(run_id, key, redact(value), synchronous=synchronous)

    def log_param(self, run_id, key, value, synchronous=None):
        return self._client.log_param(run_id, key, redact(value), synchronous=synchronous)

    def set_experiment_tag(self, experiment_id, key, value):
        return self._client.set_experiment_tag(experiment_id, key, redact(value))

    def update_run(self, run_id, status=None, name=None):
        return self._client.update_run(run_id, status, None if name is None else redact(name))

    def log_text(self, run_id, text, artifact_file):
        return self._client.log_text(run_id, redact(text), artifact_file)

    def log_dict(self, run_id, dictionary, artifact_file):
        return self._client.log_dict(run_id, _redact_tree(dictionary), artifact_file)

    def log_inputs(self, run_id, datasets=None, models=None):
        from mlflow.entities import Dataset, DatasetInput, InputTag

        def clean(d: DatasetInput) -> DatasetInput:
            ds = d.dataset
            return DatasetInput(Dataset(redact(ds.name), ds.digest, ds.source_type, redact(ds.source),
                                        ds.schema, None if ds.profile is None else redact(ds.profile)),
                                tags=[InputTag(t.key, redact(t.value)) for t in d.tags or ()])

        return self._client.log_inputs(run_id, None if datasets is None else [clean(d) for d in datasets], models)

    def log_artifact(self, run_id, local_path, artifact_path=None):
        with _redacted_copy(Path(local_path)) as path:
            return self._client.log_artifact(run_id, str(path), artifact_path)

    def log_artifacts(self, run_id, local_dir, artifact_path=None):
        with _redacted_copy(Path(local_dir)) as path:
            return self._client.log_artifacts(run_id, str(path), artifact_path)


class _redacted_copy:
    """``path`` itself if no text file in it holds a credential, else a redacted copy (a temporary
    folder, removed afterwards) under the same name."""

    def __init__(self, path: Path):
        self.path = path
        self.tmp = None

    def __enter__(self) -> Path:
        import shutil
        import tempfile

        files = [self.path] if self.path.is_file() else sorted(p for p in self.path.rglob("*") if p.is_file())
        dirty = {}
        for f in files:
            if f.suffix.lower() in TEXT_ARTIFACTS:
                try:
                    text = f.read_text()
                except (OSError, UnicodeDecodeError):
                    continue
                clean = redact(text)
                if clean != text:
                    dirty[f] = clean
        if not dirty:
            return self.path
        self.tmp = Path(tempfile.mkdtemp(prefix="sdtg-redacted-"))
        copy = self.tmp / self.path.name
        if self.path.is_file():
            copy.write_text(dirty[self.path])
            return copy
        shutil.copytree(self.path, copy, symlinks=False)
        for f, clean in dirty.items():
            (copy / f.relative_to(self.path)).write_text(clean)
        return copy

    def __exit__(self, *exc) -> None:
        if self.tmp is not None:
            import shutil

            shutil.rmtree(self.tmp, ignore_errors=True)


def redacting_client(client, uri: str | None = None) -> RedactingClient:
    """``client`` (an MlflowClient) with every write redacted; registers ``uri``'s secrets."""
    if uri is not None:
        register_secrets(uri)
    return client if isinstance(client, RedactingClient) else RedactingClient(client)
