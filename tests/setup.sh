#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh machine: the package with its dev extra,
# and Debian's Chromium for the browser tests of the viewer. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --quiet --disable-pip-version-check -e ".[dev]"
if ! command -v chromium >/dev/null 2>&1; then
  if [ "$(id -u)" = 0 ]; then apt_get="apt-get"; else apt_get="sudo apt-get"; fi
  export DEBIAN_FRONTEND=noninteractive
  $apt_get update -qq
  $apt_get install -y -qq --no-install-recommends chromium >/dev/null
fi
