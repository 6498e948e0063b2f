#!/usr/bin/env bash
# Installs everything the test suite needs on a fresh Debian machine, then lints, type-checks and
# runs all tests.
#   --under-load   run one CPU hog per core beside the suite (a busy developer machine); the
#                  suite must pass so: its tests count events and sim time, not wall-clock rates.
# Other arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
UNDER_LOAD=0
ARGS=()
for a in "$@"; do
  if [ "$a" = "--under-load" ]; then UNDER_LOAD=1; else ARGS+=("$a"); fi
done
if ! command -v /usr/bin/chromium >/dev/null 2>&1; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  $SUDO env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
# ray, export and lerobot: the scale-out tests (tests/extras.py fails them under CI when missing);
# lerobot pulls torch (≈ 12 min and 3.5 GB on a fresh machine, see docs/scale_out.md)
python -m pip install -q -e ".[dev,ray,export,lerobot]"
python -m ruff check .
python -m ruff format --check .
python -m mypy  # the whole project, strict (configured in pyproject.toml)
HOGS=()
stop_hogs() { for p in "${HOGS[@]}"; do kill "$p" 2>/dev/null || true; done; }
trap stop_hogs EXIT
if [ "$UNDER_LOAD" = 1 ]; then
  for _ in $(seq "$(nproc)"); do
    python -c "while True: pass" &
    HOGS+=("$!")
  done
  echo "test.sh: ${#HOGS[@]} CPU hogs running (pids ${HOGS[*]})"
fi
python -m pytest -q "${ARGS[@]}"
