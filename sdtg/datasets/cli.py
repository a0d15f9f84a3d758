"""``python -m sdtg.datasets`` / ``sdtg-data``: list the registered data sets, fetch one."""
from __future__ import annotations

import argparse
import sys

from sdtg.datasets.errors import DatasetError
from sdtg.datasets.fetch import DATA_DIR_ENV, MIRROR_ENV, TIME_LIMIT_S, data_dir, fetch, locate
from sdtg.datasets.catalog import REGISTRY_ENV, get_spec, registry


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdtg-data", description=(
        "Public motion-capture data sets: list them, fetch one (verified by SHA-256, cached in "
        f"${DATA_DIR_ENV} or the user cache dir, offline once cached)."))
    p.add_argument("--registry", action="append", default=[], metavar="TOML",
                   help=f"extra registry file or folder (repeatable; also ${REGISTRY_ENV})")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="the registered data sets and where they are cached")
    f = sub.add_parser("fetch", help="download (or verify) a data set; prints its folder")
    f.add_argument("name", help="a name or alias from `list`")
    f.add_argument("--dest", default=None, help=f"data root to download into (default ${DATA_DIR_ENV} "
                                                f"or {data_dir()})")
    f.add_argument("--base-url", default=None, help=f"replace the registered base URL: an http(s) URL, a file:// URL "
                                                    f"or a local folder (a mirror; also ${MIRROR_ENV})")
    f.add_argument("--retries", type=int, default=2, help="further attempts per file after a network error (default 2)")
    f.add_argument("--time-limit", type=float, default=TIME_LIMIT_S, metavar="SECONDS",
                   help=f"the most the whole fetch may take (default {TIME_LIMIT_S:g})")
    return p


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    try:
        specs = registry(args.registry)
        if args.command == "list":
            root = data_dir()
            print(f"data root: {root}")
            for spec in specs.values():
                where = locate(spec, [root])
                alias = f" (alias {', '.join(spec.aliases)})" if spec.aliases else ""
                print(f"{spec.name}{alias}: {len(spec.files)} files, {spec.license.name}, "
                      f"{'cached in ' + str(where) if where else 'not cached'}")
                if spec.title:
                    print(f"    {spec.title}")
            return 0
        spec = get_spec(args.name, args.registry)
        cached = locate(spec, [args.dest if args.dest is not None else data_dir()])
        folder = fetch(spec, dest=args.dest, base_url=args.base_url, retries=args.retries, quiet=False,
                       time_limit=args.time_limit)
        if cached is not None:           # a download prints the licence itself
            print(f"{spec.name}: {len(spec.files)} files verified in {folder}", file=sys.stderr)
            print(spec.license.text(), file=sys.stderr)
        print(folder)
        return 0
    except DatasetError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    raise SystemExit(main())
