"""``python -m support.slurm``: the one-node Slurm cluster of CI (``tests/`` on ``PYTHONPATH``).

  up [--root DIR] [--cpus N]   start it unless it runs (idempotent), check it, print its environment
  status [--root DIR]          exit 0 and print the environment if it runs, else exit 1
  env [--root DIR]             print the clients' environment (shell ``export`` lines)
  down [--root DIR]            cancel its jobs and stop its daemons by their recorded PIDs

DIR defaults to $SDTG_SLURM_ROOT or /var/tmp/sdtg-slurm.
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time

from support.slurm import cluster as cluster_mod


def _exports(cluster: cluster_mod.Cluster) -> str:
    return f"export SLURM_CONF={shlex.quote(str(cluster.slurm_conf))}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m support.slurm", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("up", "status", "env", "down"):
        p = sub.add_parser(name)
        p.add_argument("--root", default=None, help="the cluster's folder")
        if name == "up":
            p.add_argument("--cpus", type=int, default=2, help="CPUs the node offers (default 2)")
            p.add_argument("--no-system-conf", action="store_true",
                           help="do not link /etc/slurm/slurm.conf to the generated file")
    args = parser.parse_args(argv)
    root = args.root or cluster_mod.default_root()

    if args.command == "up":
        t0 = time.perf_counter()
        cluster, started = cluster_mod.up(root, cpus=args.cpus, link_system_conf=not args.no_system_conf)
        ready = cluster_mod.check(cluster)      # sinfo + srun hostname, also when it was running already
        print(f"slurm: {'started' if started else 'already running'} in {cluster.root} "
              f"({time.perf_counter() - t0:.1f} s): " + ", ".join(f"{s.name} pid {s.pid}" for s in cluster.services),
              file=sys.stderr)
        print(f"slurm: sinfo: {ready['sinfo']}; srun hostname: {ready['srun_hostname']}", file=sys.stderr)
        print(_exports(cluster))
    elif args.command in ("status", "env"):
        cluster = cluster_mod.running(root)
        if cluster is None:
            print(f"no Slurm cluster running in {root}", file=sys.stderr)
            return 1
        print(_exports(cluster))
    elif args.command == "down":
        try:
            stopped = cluster_mod.down(root)
        except FileNotFoundError as err:
            print(err, file=sys.stderr)
            return 1
        print("stopped: " + (", ".join(stopped) or "nothing was running"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
