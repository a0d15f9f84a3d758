#!/usr/bin/env bash
# Headless Chromium for tests/test_reports.py (the report opened in a browser: console errors,
# images loaded, screenshot) and tests/test_dashboard.py (MLflow's UI as the README opens it).
# Debian's package; idempotent: does nothing when chromium is present.
# Fails (non-zero) when Chromium cannot be installed: under .ci/run the browser test may not skip.
set -euo pipefail

if command -v chromium >/dev/null 2>&1 || [ -x /usr/bin/chromium ]; then
  echo "chromium present: $( (chromium --version || /usr/bin/chromium --version) 2>/dev/null | tail -n 1)"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then
  if command -v sudo >/dev/null 2>&1; then
    SUDO="sudo"
  else
    echo "chromium is not installed and this user cannot run apt-get (no root, no sudo):" \
         "tests/test_reports.py's browser test cannot run" >&2
    exit 1
  fi
fi

export DEBIAN_FRONTEND=noninteractive
# Retry the package index a few times (a transient mirror hiccup should not sink CI); if
# Chromium still cannot be installed, CI stops here: its browser test must run, not skip.
for attempt in 1 2 3; do
  $SUDO apt-get update -qq && break
  sleep 10
done
if ! $SUDO apt-get install -y -qq --no-install-recommends chromium fonts-dejavu-core; then
  echo "could not install chromium: tests/test_reports.py's browser test cannot run" >&2
  exit 1
fi
chromium --version
