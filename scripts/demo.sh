#!/usr/bin/env bash
# Sets up everything (scripts/setup.sh), then runs the rtsceres demo workflow.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
source scripts/setup.sh
echo "==> rtsceres demo"
.venv/bin/python -m rtsceres demo "$@"
