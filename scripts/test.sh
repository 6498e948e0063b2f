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
# Two passes. First every test but the browser tests, on BIMANUAL_TEST_WORKERS pytest workers
# (default 2; tests/conftest.py keeps each module on one worker, its tests in order); then the
# browser tests alone, serially in file order: a software-WebGL page beside a second busy worker
# starved and timing-bound waits failed (docs/results.md, sessions 10 and 13). 0 = one serial run.
WORKERS="${BIMANUAL_TEST_WORKERS:-2}"
if [ "$WORKERS" = 0 ]; then
  python -m pytest -q "${ARGS[@]}"
  exit
fi
RC=0
pass_() {  # one pytest pass; "no tests collected" (5: arguments naming only the other kind) is fine
  local rc=0
  python -m pytest -q "$@" || rc=$?
  if [ "$rc" != 0 ] && [ "$rc" != 5 ] && [ "$RC" = 0 ]; then RC=$rc; fi
}
pass_ -n "$WORKERS" --dist loadgroup -m "not browser" "${ARGS[@]}"
pass_ -m browser "${ARGS[@]}"
exit "$RC"
