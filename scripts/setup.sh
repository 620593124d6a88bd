#!/usr/bin/env bash
# Set up everything usdhair needs on Debian 12, idempotently (a second run takes a second):
#   - Debian packages: OpenVDB's Python module (pyopenvdb 10) and tools (vdb_print), python3-venv;
#   - .venv/ made from Debian's Python with --system-site-packages, so that it sees pyopenvdb;
#   - NumPy pinned to 1.26 there (pyopenvdb 10 is built for NumPy 1.x; VFX Reference Platform
#     CY2025), and usdhair installed editable with its test extras, versions from constraints.txt.
# Runs as root, or as a user with sudo.
set -euo pipefail
cd "$(dirname "$0")/.."

APT_PACKAGES=(python3-openvdb libopenvdb-tools python3-venv)
missing=()
for pkg in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  echo "setup: installing Debian packages: ${missing[*]}" >&2
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# Debian's own interpreter: python3-openvdb is built for it, not for any other python3 on PATH.
PY=/usr/bin/python3
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c 'import sys; sys.exit(0 if sys.prefix != sys.base_prefix else 1)' 2>/dev/null; then
  rm -rf .venv
  "$PY" -m venv --system-site-packages .venv
fi

stamp=.venv/.usdhair-setup
want=$(cat pyproject.toml constraints.txt scripts/setup.sh | sha256sum | cut -d' ' -f1)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing Python packages into .venv" >&2
  .venv/bin/python -m pip install -q --disable-pip-version-check -c constraints.txt -e ".[test]"
  echo "$want" > "$stamp"
fi

.venv/bin/python - <<'PY'
import numpy, usdhair
from usdhair import vdb
assert numpy.__version__.startswith("1.26"), numpy.__version__
vdb.module()
from usdhair import kernels  # compiles the kernels once per machine (cached)
PY
