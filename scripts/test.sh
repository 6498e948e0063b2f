#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh Debian machine, then lints, type-checks and
# runs all tests.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v /usr/bin/chromium >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
python -m pip install -q -e ".[dev]"
python -m ruff check .
python -m ruff format --check .
python -m mypy  # the whole project, strict (configured in pyproject.toml)
python -m pytest -q "$@"
