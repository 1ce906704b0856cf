#!/usr/bin/env bash
# Campbell diagrams side by side, ROSS and freerotor: see benches/ross_compare.py.
#   bash benches/ross_compare.sh --install   # venv target/ross-venv with ROSS 2.3.x, then compare
#   bash benches/ross_compare.sh [OPTIONS]   # compare (--help for the options)
set -euo pipefail
cd "$(dirname "$0")/.."
exec python3 benches/ross_compare.py "$@"
