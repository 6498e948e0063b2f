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
# ray and export: the scale-out tests (tests/extras.py fails them under CI when missing)
python -m pip install -q -e ".[dev,ray,export]"
# LeRobot (the export's loader test) in its own virtualenv, kept between runs: its pins would
# downgrade numpy here (opencv-python-headless: numpy < 2.3); torch makes the first install 12-19 min
LEROBOT_PIN="$(python -c 'import tomllib; deps = tomllib.load(open("pyproject.toml", "rb"))["project"]["optional-dependencies"]["lerobot"]; print(next(d for d in deps if d.startswith("lerobot==")))')"
LEROBOT_VENV="${BIMANUAL_LEROBOT_VENV:-$HOME/.cache/bimanual/venv-${LEROBOT_PIN//=/-}}"
if ! "$LEROBOT_VENV/bin/python" -c "import lerobot.datasets.lerobot_dataset" >/dev/null 2>&1; then
  python -m venv "$LEROBOT_VENV"
  "$LEROBOT_VENV/bin/python" -m pip install -q "$LEROBOT_PIN"
fi
export BIMANUAL_LEROBOT_PYTHON="$LEROBOT_VENV/bin/python"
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
# BIMANUAL_TEST_WORKERS=2: two pytest workers (tests/conftest.py: browser tests on one worker in
# file order, other tests with their module; 10-12 min instead of 16 on 2 cores). Serial by
# default: beside a second worker the software-WebGL page starved and two timing-bound tests
# failed in 2 of 3 clean runs (docs/results.md, session 10).
WORKERS="${BIMANUAL_TEST_WORKERS:-0}"
XDIST=()
[ "$WORKERS" != 0 ] && XDIST=(-n "$WORKERS" --dist loadgroup)
python -m pytest -q "${XDIST[@]}" "${ARGS[@]}"
