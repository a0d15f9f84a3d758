#!/usr/bin/env bash
# tests/test_scaling.py needs Debian's PostgreSQL server, iproute2 (`ip netns`: Ray's head runs in a
# loopback-only network namespace) and the `ray` and `slurm` extras in the test venv.
# Idempotent: installs only what is missing. Runs as root in CI (apt-get).
set -euo pipefail
cd "$(dirname "$0")/../.."
: "${VENV:?set VENV to the virtual environment to install into}"

missing=()
ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1 || missing+=(postgresql)
command -v ip >/dev/null 2>&1 || missing+=(iproute2)
if [ ${#missing[@]} -gt 0 ]; then
  echo "apt-get install ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  for attempt in 1 2 3; do        # a transient mirror hiccup should not sink CI
    apt-get update -qq && break
    sleep 10
  done
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# ray extra: hydra-ray-launcher + ray + cloudpickle<3 (+ joblib<1.6 to match) + psycopg;
# slurm extra: hydra-submitit-launcher (its config is checked without a Slurm cluster).
"$VENV/bin/pip" install --quiet -e '.[ray,slurm]'
"$VENV/bin/python" - <<'PY'
from importlib.metadata import version
print("scaling set:", ", ".join(f"{d} {version(d)}" for d in (
    "hydra-core", "hydra-ray-launcher", "ray", "cloudpickle", "mlflow", "psycopg", "hydra-submitit-launcher")))
PY
