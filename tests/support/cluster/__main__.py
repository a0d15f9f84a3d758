"""``python -m support.cluster``: a one-machine trial cluster and checks against a server.

  up DIR [--netns NAME] [--num-cpus N]   start PostgreSQL, mlflow server, Ray head; print env
  env DIR                                print the driver's environment (shell ``export`` lines)
  down DIR                               stop them by the PIDs in DIR/stack.json
  runs URI EXPERIMENT                    every run of EXPERIMENT on tracking server URI, as JSON
  wait-run URI EXPERIMENT NAME [--status S] [--timeout T]
                                         wait for run NAME to have status S; print it as JSON
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys

from support.cluster import runs, stack


def _exports(st: stack.Stack) -> str:
    env = stack.driver_env(st, base={})
    lines = [f"export {k}={shlex.quote(v)}" for k, v in sorted(env.items())]
    if st.netns:
        lines.append(f"# the services listen inside network namespace {st.netns}: run drivers with "
                     f"`ip netns exec {st.netns} ...`")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m support.cluster", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p_up = sub.add_parser("up", help="start the stack in DIR")
    p_up.add_argument("dir")
    p_up.add_argument("--netns", help="run everything in this network namespace (created, loopback only)")
    p_up.add_argument("--num-cpus", type=int, default=2)
    for name in ("env", "down"):
        sub.add_parser(name).add_argument("dir")
    p_runs = sub.add_parser("runs", help="runs of an experiment as JSON")
    p_runs.add_argument("uri")
    p_runs.add_argument("experiment")
    p_wait = sub.add_parser("wait-run", help="wait for a run to reach a status")
    p_wait.add_argument("uri")
    p_wait.add_argument("experiment")
    p_wait.add_argument("name")
    p_wait.add_argument("--status", default="RUNNING")
    p_wait.add_argument("--timeout", type=float, default=120.0)
    args = parser.parse_args(argv)

    if args.command == "up":
        st = stack.up(args.dir, netns=args.netns, create_netns=bool(args.netns), num_cpus=args.num_cpus)
        print(_exports(st))
    elif args.command == "env":
        print(_exports(stack.Stack.load(args.dir)))
    elif args.command == "down":
        stopped = stack.down(args.dir)
        print("stopped: " + (", ".join(stopped) or "nothing was running"))
    elif args.command == "runs":
        json.dump(runs.experiment_runs(args.uri, args.experiment), sys.stdout)
        print()
    elif args.command == "wait-run":
        try:
            record = runs.wait_for_run(args.uri, args.experiment, args.name, args.status, args.timeout)
        except TimeoutError as err:
            print(err, file=sys.stderr)
            return 1
        print(json.dumps(record), flush=True)     # one line, at once: a caller may act on it
    return 0


if __name__ == "__main__":
    sys.exit(main())
