"""``python -m reports.studies``: a study's tables from its tracked runs, or every docs/ table regenerated.

    python -m reports.studies --list
    python -m reports.studies --study NAME [--sweep-id ID] [--out FILE]
    python -m reports.studies --docs [--check] [--docs-dir DIR] [--block STUDY/TABLE ...]

``--tracking-uri`` (default ``$MLFLOW_TRACKING_URI``, else the project's ``mlflow.db``) names the
store.  Exit status: 0; 2 when a study has no tracked runs (``--study``), or, with ``--docs
--check``, 1 when a docs table differs from what its runs give.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from reports.redaction import redacted, register_store

PROJECT_ROOT = Path(__file__).resolve().parents[2]
EXIT_NO_RUNS = 2
EXIT_STALE = 1
EXIT_USAGE = 64          # a malformed argument (sysexits' EX_USAGE)


def parse_args(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m reports.studies", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tracking-uri", default=None,
                   help="MLflow tracking URI (default: $MLFLOW_TRACKING_URI, else sqlite:///<project root>/mlflow.db)")
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--list", action="store_true", help="list the study views")
    what.add_argument("--study", default=None, help="write this study's tables (Markdown) from its tracked runs")
    what.add_argument("--docs", action="store_true", help="regenerate every marked docs table from tracked runs")
    p.add_argument("--sweep-id", default=None, help="with --study: only this sweep of the study")
    p.add_argument("--out", default=None, help="with --study: write the Markdown here (default: print it)")
    p.add_argument("--check", action="store_true", help="with --docs: change nothing, exit 1 if a table is stale")
    p.add_argument("--docs-dir", default=str(PROJECT_ROOT / "docs"), help="with --docs: the pages' folder")
    p.add_argument("--block", action="append", default=None, metavar="STUDY/TABLE",
                   help="with --docs: regenerate only this block (repeatable; the others are kept), so blocks "
                        "measured in different stores each come from their own")
    return p.parse_args(argv)


def docs_renderer(tracking_uri: str, say):
    """``render(study, table)`` for :func:`reports.studies.docs.regenerate`: each study collected once;
    None (block kept) when the study has no tracked runs or no such table."""
    from reports.collect import CollectError
    from reports.studies import provenance, study_tables
    from reports.studies.docs import block_table

    cache: dict = {}

    def render(name: str, table: str):
        table = block_table(table)            # a tagged block shows its table's rendering
        if name not in cache:
            try:
                cache[name] = study_tables(tracking_uri, name)
            except (CollectError, KeyError) as e:
                say(f"study {name}: {e}; its blocks are left as they are")
                cache[name] = None
        if cache[name] is None:
            return None
        tables, sweeps, n_runs = cache[name]
        if table not in tables:
            say(f"study {name} has no table {table!r} (tables: {', '.join(tables)}); the block is left as it is")
            return None
        return tables[table].markdown() + "\n\n" + provenance(name, sweeps, n_runs)

    return render


def main(argv=None) -> int:
    """The command line (see the module docstring); returns the exit status."""
    from reports.build import default_tracking_uri
    from reports.collect import CollectError
    from reports.studies import STUDIES, render_study
    from reports.studies.docs import only_blocks, regenerate

    from experiments.redact import install_log_redaction

    install_log_redaction()
    args = parse_args(argv)

    def say(text):
        print(redacted(text), file=sys.stderr)

    uri = args.tracking_uri or default_tracking_uri()
    register_store(uri)              # its secret masked in every message, quoted or not
    if args.list:
        width = max(map(len, STUDIES))
        for name, s in sorted(STUDIES.items()):
            print(f"{name:<{width}}  {s.summary}")
        return 0
    if args.study is not None:
        try:
            text = render_study(uri, args.study, args.sweep_id)
        except (CollectError, KeyError) as e:
            say(f"reports.studies: {e}")
            return EXIT_NO_RUNS
        if args.out:
            Path(args.out).write_text(text)
            say(f"wrote {args.out}")
        else:
            sys.stdout.write(text)
        return 0
    pages = sorted(Path(args.docs_dir).glob("*.md"))
    render = docs_renderer(uri, say)
    if args.block:
        try:
            render = only_blocks(render, args.block)
        except ValueError as e:
            say(f"reports.studies: --block: {e}")
            return EXIT_USAGE
    result = regenerate(pages, render, check=args.check)
    stale = False
    for page, (replaced, kept, changed) in result.items():
        shown = ", ".join(f"{s}/{t}" for s, t in replaced) or "none"
        say(f"{page}: {len(replaced)} table(s) from tracked runs ({shown}), {len(kept)} left as they were"
            + ("; changed" if changed else "; unchanged") + (" (--check: not written)" if args.check and changed else ""))
        stale |= changed
    return EXIT_STALE if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
