#!/usr/bin/env bash
# Set up (idempotent), then run the main job on a bundled sample: guides for the short sample.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
exec .venv/bin/usdhair process samples/short_groove.usdc "$@"
