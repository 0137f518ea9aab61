#!/usr/bin/env bash
# Sets up everything (scripts/setup.sh), then runs the rtsceres demo workflow.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
echo "==> rtsceres demo"
# The demo's own output directory is refreshed on every run; pass --out DIR to keep another one.
.venv/bin/python -m rtsceres demo --out rtsceres-demo --overwrite "$@"
