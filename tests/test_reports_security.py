"""No credential and no markup from the runs reaches the report (issue 22, items 2 and 9).

Credentials: a tracking URI with a secret in four forms (user and password, a bare token, a
query string, a password with quotes, spaces and a slash), placed where a real sweep puts it:
the store the report names, the sweep's command-line overrides, a parameter of every run, a
failure detail cut at the reasons table's limit, and MLflow's own error messages (which quote
the URI they failed to reach: produced here by a real MLflow client against a closed port).
Neither rendering, no line ``python -m reports.build`` prints and no exception :func:`build`
raises may hold any part of the secret.

Markup: text read from the runs (a take's name, a run name, a failure detail) carrying raw
HTML, an autolink, a link and an image must show as text in both formats: the HTML has only
the writer's own tags, the Markdown no raw tag, comment or link syntax except the writer's own.
"""
from __future__ import annotations

import html
import re
import socket
import traceback
from html.parser import HTMLParser

import pandas as pd
import pytest

from reports import html as report_html
from reports import markdown as report_md
from reports.collect import SweepData, derive
from reports.document import Bullets, Cell, Figure, Heading, Paragraph, Report, Section, Table
from reports.sections.fits import DETAIL_LIMIT


def _closed_port() -> int:
    """A local TCP port nothing listens on (bound, then released)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


PORT = _closed_port()
HOST = f"127.0.0.1:{PORT}"
#: name -> (tracking URI, fragments of its secret that must appear nowhere).
URIS = {
    "user-password": (f"http://alice:S3CRET@{HOST}", ["S3CRET"]),
    "token-only": (f"http://:T0KEN9@{HOST}", ["T0KEN9"]),
    "query-token": (f"http://{HOST}/?token=QT0KEN7", ["QT0KEN7"]),
    "odd-password": (f"http://bob:Zq1'Yw2 \"Xv3/Ut4\"@{HOST}", ["Zq1", "Yw2", "Xv3", "Ut4"]),
}
FORMS = pytest.mark.parametrize("form", list(URIS))


@pytest.fixture
def fast_mlflow(monkeypatch):
    """MLflow's HTTP client gives up at once on the closed port (no retries with back-off)."""
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
    monkeypatch.setenv("MLFLOW_HTTP_REQUEST_TIMEOUT", "5")


def _leaks(text: str, secrets) -> list:
    return [s for s in secrets if s in text]


# -- a sweep that quotes its tracking URI everywhere ------------------------------------------------------

def _run(i, outcome="ok", detail="", **params):
    failed = outcome != "ok"
    row = {"run_id": f"r{i:03d}", "status": "FAILED" if failed else "FINISHED",
           "start_time": pd.Timestamp("2026-01-01", tz="UTC") + pd.Timedelta(seconds=i),
           "params.structure.name": "dtg" if not failed else "full", "params.hmm.n_states": "4",
           "params.hmm.n_mix": "2", "params.hmm.seed": str(i), "params.data.holdout": "null",
           "params.data.train.0.name": "walk_a.bvh", "params.data.train.0.label": "a",
           "params.data.train.0.theta": "0.0", "params.data.train.0.measured": "0.1",
           "tags.sdtg.outcome": outcome, "tags.sdtg.outcome_detail": detail or outcome,
           "tags.mlflow.runName": f"run-{i}", "metrics.fit_failed": float(failed),
           "metrics.n_features": 100.0, "metrics.n_train_frames": 400.0}
    row.update({f"params.{k}": v for k, v in params.items()})
    return row


def _sweep(uri: str, rows) -> SweepData:
    df = derive(pd.DataFrame(rows))
    parent = pd.Series({"run_id": "p000", "status": "FINISHED", "tags.mlflow.runName": "sweep-1",
                        "params.sweep.overrides": f"structure=dtg,full tracking.uri={uri}"})
    return SweepData(uri, "1", "paper", parent, df, df.iloc[0:0],
                     pd.DataFrame(columns=["run_id", "key", "step", "value"]))


def _report(data: SweepData) -> Report:
    """The sections that show what a sweep says about itself: setup (store, overrides, parameters),
    singularity (failure details), all runs, and the artifacts that could not be read."""
    from reports.assembly import ReportBuilder
    from reports.sections.fits import singularity_section
    from reports.sections.runs import runs_section, unreadable_artifacts
    from reports.sections.setup import setup_section

    builder = ReportBuilder(data, "Generated <time>", float64_checks=[])
    sections = [setup_section(builder), singularity_section(builder), runs_section(builder)]
    sections[-1].add(*unreadable_artifacts(data))
    return Report("sdtg ablation report", f"sweep {data.sweep_id}", "Generated <time>", sections)


def _failure_detail(uri: str, secret: str) -> str:
    """A crash message that quotes the URI with the reasons table's cut in the middle of ``secret``
    (a cut before redaction would leave its first half without what marks it as a secret)."""
    middle = uri.index(secret) + len(secret) // 2
    lead = "x" * (DETAIL_LIMIT - 3 - len(" could not log to ") - middle)
    return f"{lead} could not log to {uri}: connection refused"


@FORMS
def test_no_credential_reaches_either_rendering(form, fast_mlflow, tmp_path):
    uri, secrets = URIS[form]
    detail = _failure_detail(uri, secrets[0])
    rows = [_run(0, **{"tracking.uri": uri}), _run(1, **{"tracking.uri": uri}),
            _run(2, "error", detail, **{"tracking.uri": uri})]
    data = _sweep(uri, rows)
    # a real MLflow error: the artifact store behind the URI cannot be reached
    assert data.artifact("r000", "model") is None
    assert data.artifact_errors and data.artifact_errors[0][:2] == ("r000", "model")
    assert _leaks(str(data.artifact_errors), secrets) == []
    report = _report(data)
    (reasons,) = [b for s in report.sections for b in s.blocks if getattr(b, "id", "") == "failure-reasons"]
    cut = reasons.rows[0][-1].text
    assert len(detail) > DETAIL_LIMIT and cut.endswith("...") and len(cut) <= DETAIL_LIMIT
    assert _leaks(cut, [secrets[0][:len(secrets[0]) // 2]]) == []       # not even the half before the cut
    page = report_html.render(report)
    md = report_md.render(report)
    for name, text in (("html", html.unescape(page)), ("markdown", md)):
        assert _leaks(text, secrets) == [], name
        # still says where the runs are: the host is shown, only the secret is masked
        assert "Tracking store: http://" in text and HOST in text, name
        assert "Sweep command-line overrides: structure=dtg,full tracking.uri=http://" in text, name
        assert "could not log to http://" in text and "1 artifact(s) could not be read" in text, name
    # the files the build writes (and uploads) are these renderings
    assert report_md.write(report, tmp_path / "report.md").read_text(encoding="utf-8") == md
    assert report_html.write(report, tmp_path / "report.html").read_text(encoding="utf-8") == page


@FORMS
def test_build_messages_name_the_store_without_its_secret(form, fast_mlflow, tmp_path, capsys):
    from reports.build import EXIT_NOTHING_TO_REPORT, main

    uri, secrets = URIS[form]
    code = main(["--tracking-uri", uri, "--sweep-id", "abc123", "--no-log", "--out", str(tmp_path / "out")])
    out, err = capsys.readouterr()
    assert _leaks(out + err, secrets) == []
    # the one-line reason (MLflow could not reach the store) names the sweep and the host
    assert code == EXIT_NOTHING_TO_REPORT
    (line,) = [ln for ln in err.splitlines() if ln.startswith("reports.build:")]
    assert line.startswith("reports.build: sweep id 'abc123': could not be read from http://") and HOST in line
    assert any("opening the tracking store http://" in ln and HOST in ln for ln in err.splitlines())
    assert not (tmp_path / "out").exists()


@FORMS
def test_build_raises_without_the_secret_or_the_raw_error_chained(form, fast_mlflow, tmp_path):
    from reports.build import build

    uri, secrets = URIS[form]
    lines = []
    with pytest.raises(Exception) as info:
        build(uri, experiment="paper", out=tmp_path / "out", log=False, steps=lines.append)
    shown = "".join(traceback.format_exception(info.value))
    assert _leaks(shown, secrets) == [] and _leaks(str(info.value), secrets) == []
    assert type(info.value).__name__ == "ReportBuildError" and HOST in str(info.value)
    assert re.match(r"\w*Exception: ", str(info.value))          # names what MLflow raised
    # the raw MLflow exception (its message quotes the URI) is neither the cause nor the context
    assert info.value.__cause__ is None and info.value.__context__ is None
    assert lines and _leaks("\n".join(lines), secrets) == [] and HOST in lines[0]


# -- markup from the runs ----------------------------------------------------------------------------------

#: Markup a take name, run name or failure detail could carry.
PAYLOADS = ("x<img src=x onerror=alert(1)>", "<script>alert(2)</script>", "<!-- hidden -->",
            "<https://evil.example/auto>", "[click](javascript:alert(3))", "![pixel](https://evil.example/p.png)",
            "</td></tr></table><b>bold</b>", "line one\n<div onclick=alert(4)>block</div>")
HOSTILE = " ".join(PAYLOADS)
#: The tags the HTML writer itself emits.
WRITER_TAGS = {"html", "head", "meta", "title", "style", "body", "header", "h1", "p", "nav", "a", "main",
               "section", "h2", "h3", "ul", "li", "div", "table", "caption", "thead", "tr", "th", "tbody", "td",
               "figure", "img", "figcaption"}


class _Tags(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.text, self.comments = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)

    def handle_comment(self, data):
        self.comments.append(data)


def _every_block(text: str) -> Report:
    """A report with ``text`` in every place a writer puts text."""
    png = bytes.fromhex("89504e470d0a1a0a")
    blocks = [Paragraph(text), Paragraph(text, css="note"), Bullets([text, text]), Heading(text, "h"),
              Table("t", text, [text, "n"], [[Cell(text, text), Cell("1", 1.0, run_id=text, key=text)]], text),
              Figure("f", text, png, alt=text)]
    return Report(text, text, "Generated <time>", [Section("s1", text, blocks)])


def _check_html(page: str, n_figures: int) -> None:
    parsed = _Tags()
    parsed.feed(page)
    assert {t for t, _ in parsed.tags} <= WRITER_TAGS
    assert not any(k.startswith("on") for _, attrs in parsed.tags for k in attrs)
    assert parsed.comments == []
    assert [a["src"][:15] for t, a in parsed.tags if t == "img"] == ["data:image/png;"] * n_figures
    assert all(a.get("href", "#").startswith("#") for t, a in parsed.tags if t == "a")
    shown = "".join(parsed.text)
    assert "x<img src=x onerror=alert(1)>" in shown and "<script>alert(2)</script>" in shown   # shown as text


_ANCHOR = re.compile(r'^<a id="[\w-]+"></a>$', re.M)
_FIGURE_REF = re.compile(r"^!\[[^\]\n]*\]\(figures/[\w.-]+\)$", re.M)
_SECTION_LINK = re.compile(r"\]\(#[\w-]+\)")


def _check_markdown(md: str, n_sections: int, n_figures: int) -> None:
    assert len(_ANCHOR.findall(md)) == n_sections and len(_FIGURE_REF.findall(md)) == n_figures
    rest = _SECTION_LINK.sub("", _FIGURE_REF.sub("", _ANCHOR.sub("", md)))    # the writer's own, nothing else
    # CommonMark raw HTML and autolinks all start with '<' and a letter, '/', '!' or '?'
    assert re.findall(r"<[A-Za-z/!?][^\n]{0,30}", rest) == []
    assert "](" not in rest                      # no inline link or image of the data's
    assert "x&lt;img src=x onerror=alert(1)>" in md        # the text is kept, as text


def test_markup_in_every_block_shows_as_text_in_both_formats():
    report = _every_block(HOSTILE)
    _check_html(report_html.render(report), n_figures=1)
    _check_markdown(report_md.render(report), n_sections=1, n_figures=1)


def test_a_take_named_with_markup_stays_text_in_both_formats():
    uri = "sqlite:////tmp/nowhere/mlflow.db"
    rows = [_run(0), _run(1), _run(2, "error", "crashed on <iframe src=https://evil.example></iframe>")]
    for r in rows:
        r["params.data.train.0.name"] = "walk_x<img src=x onerror=alert(1)>.bvh"
        r["tags.mlflow.runName"] = "run<script>alert(2)</script>"
    report = _report(_sweep(uri, rows))
    page, md = report_html.render(report), report_md.render(report)
    _check_html(page, n_figures=sum(isinstance(b, Figure) for s in report.sections for b in s.blocks))
    _check_markdown(md, n_sections=len(report.sections),
                    n_figures=sum(isinstance(b, Figure) for s in report.sections for b in s.blocks))
    assert "| 0 | walk_x&lt;img src=x onerror=alert(1)>.bvh | a |" in md        # the training-takes row
    assert "crashed on &lt;iframe" in md and "run&lt;script>alert(2)&lt;/script>" in md


def test_markdown_cells_keep_their_pipe_and_backslash_escapes():
    report = _every_block("a|b\\c")
    md = report_md.render(report)
    assert "| a\\|b\\\\c | n |" in md                       # header row
    assert "> a|b\\c" in md and "### a|b\\c" in md           # outside tables only markup is touched
