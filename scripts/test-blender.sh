#!/usr/bin/env bash
# Optional: check the output against Blender's own USD importer (Blender 4.5 LTS as the bpy
# module from PyPI, about 370 MB, Python 3.11). Not part of scripts/test.sh, where the test
# skips because bpy is absent. Set-up is idempotent; bpy lives in .venv-blender/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
if [ ! -x .venv-blender/bin/python ]; then
  /usr/bin/python3 -m venv --system-site-packages .venv-blender
fi
.venv-blender/bin/python -c 'import bpy' 2>/dev/null || \
  .venv-blender/bin/python -m pip install -q --disable-pip-version-check "bpy>=4.5,<4.6" "numpy==1.26.4"
site=$(.venv/bin/python -c 'import site; print(site.getsitepackages()[0])')
PYTHONPATH="$site:$PWD" exec .venv-blender/bin/python -m pytest -q tests/test_interop.py -k blender -p no:cacheprovider "$@"
