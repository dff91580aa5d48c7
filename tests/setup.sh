#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh machine: the package with every extra
# ([all]: the sweep tools) and the dev extra (pytest, pytest-timeout, ruff, ...),
# Debian's Chromium for the browser tests of the viewer and gcc for the compiled CasADi code.
# Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."
python -m pip install --quiet --disable-pip-version-check -e ".[all,dev]"
# Debian packages: Chromium (browser tests of the viewer), gcc (compiled CasADi code).
missing=()
command -v chromium >/dev/null 2>&1 || missing+=(chromium)
command -v gcc >/dev/null 2>&1 || missing+=(gcc libc6-dev)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ]; then apt_get="apt-get"; else apt_get="sudo apt-get"; fi
  export DEBIAN_FRONTEND=noninteractive
  $apt_get update -qq
  $apt_get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
