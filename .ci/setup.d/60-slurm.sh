#!/usr/bin/env bash
# tests/test_slurm.py needs a running one-node Slurm cluster: Debian's slurm-wlm (slurmctld, slurmd,
# the clients) with munge, and slurmdbd with a MariaDB server for accounting (submitit follows its jobs
# with sacct); PostgreSQL for the tracking server comes from 50-scaling.sh, and so does the slurm extra
# (installed again here, so this script also works alone).
# Idempotent: installs only what is missing and starts the cluster only if it is not running
# (tests/support/slurm: its files in /var/tmp/sdtg-slurm, daemons recorded by PID in cluster.json).
# Runs as root in CI (apt-get; the daemons run as root). No systemd is needed: the daemons run in the
# foreground of their own sessions, with Debian's policy-rc.d keeping apt from starting its own.
# Stop it with: PYTHONPATH=tests "$VENV/bin/python" -m support.slurm down
set -euo pipefail
cd "$(dirname "$0")/../.."
: "${VENV:?set VENV to the virtual environment to install into}"

missing=()
command -v munged >/dev/null 2>&1 || missing+=(munge)
command -v slurmctld >/dev/null 2>&1 || missing+=(slurmctld)
command -v slurmd >/dev/null 2>&1 || missing+=(slurmd)
command -v sbatch >/dev/null 2>&1 || missing+=(slurm-client)
command -v slurmdbd >/dev/null 2>&1 || missing+=(slurmdbd)
command -v mariadbd >/dev/null 2>&1 || missing+=(mariadb-server)
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || missing+=(postgresql)
if [ ${#missing[@]} -gt 0 ]; then
  echo "apt-get install ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  for attempt in 1 2 3; do        # a transient mirror hiccup should not sink CI
    apt-get update -qq && break
    sleep 10
  done
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# slurm extra: hydra-submitit-launcher (+ submitit) and psycopg (mlflow server's PostgreSQL driver);
# 50-scaling.sh has usually installed it already.
"$VENV/bin/python" -c 'import hydra_plugins.hydra_submitit_launcher, submitit, psycopg' 2>/dev/null \
  || "$VENV/bin/pip" install --quiet -e '.[slurm]'
"$VENV/bin/python" - <<'PY'
from importlib.metadata import version
print("slurm set:", ", ".join(f"{d} {version(d)}" for d in ("hydra-submitit-launcher", "submitit", "psycopg")))
PY
echo "slurm: $(sinfo -V 2>/dev/null || echo 'sinfo missing'), $(munged -V 2>&1 | head -1)"

# Start the cluster unless it runs (then only re-check it): sinfo lists the partition with the node idle,
# and `srun hostname` runs a job step on it.
PYTHONPATH=tests "$VENV/bin/python" -m support.slurm up
