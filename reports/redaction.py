"""The one door report text leaves by: every credential masked before anything is written, printed or raised.

A tracking URI may carry a secret (``http://user:password@host``, ``http://:token@host``,
``http://host/?token=...``), and run parameters, sweep overrides, failure details and MLflow's
own error messages quote it.  The report is uploaded to the tracking server and read by
anyone with access to the runs, so nothing it writes may keep the secret.  Every sink of
:mod:`reports` calls :func:`redacted`:

- both renderings: every text, cell, caption, attribute and heading of :mod:`reports.html`
  (through :func:`reports.html.escaped`) and of :mod:`reports.markdown`;
- the build's step lines, printed messages, tracebacks and exceptions (:mod:`reports.build`,
  :class:`reports.collect.CollectError`), and the log records of a ``python -m reports.build``
  process (:func:`experiments.redact.install_log_redaction`);
- the places text is cut short (a failure detail, an artifact error): redacted *before* the
  cut, so a cut cannot leave a credential the pattern no longer recognises.

What counts as a credential, and how it is masked, is :func:`experiments.redact.redact`, the
project's one definition; this module only makes every report sink go through it.
"""
from __future__ import annotations

from experiments.redact import redact, register_secrets


def redacted(text) -> str:
    """``text`` (any object, as ``str``) with every credential masked by :func:`experiments.redact.redact`."""
    return redact(str(text))


def redacted_cut(text, limit: int, ellipsis: str = "...") -> str:
    """``text`` redacted, then cut to at most ``limit`` characters (ending in ``ellipsis`` when cut)."""
    clean = redacted(text)
    return clean if len(clean) <= limit else clean[:limit - len(ellipsis)] + ellipsis


def register_store(tracking_uri, *texts) -> None:
    """Mask the secrets of ``tracking_uri`` (and of any URL in ``texts``) in every later sink.

    The pattern in :func:`experiments.redact.redact` cannot find a password that holds spaces, quotes
    or a ``/`` once it is quoted inside other text; the store's own URI is known whole, so its
    secret is registered and masked wherever it appears, in whatever form.
    """
    register_secrets(str(tracking_uri), *[str(t) for t in texts])
