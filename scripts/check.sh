#!/usr/bin/env bash
# The test command: setup (apt + pip + catkin build), lint, Python 3.8 syntax check, rostests, unit tests, and
# the unit tests again on Python 3.8 where an interpreter exists.
# Exits non-zero if any step fails; every step runs so one report shows all failures; pytest's summary
# line (Python 3.8, then the main one above it) comes last.
set -uo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
failed=()
step() { echo; echo "[check] === $* ==="; }

step "setup"
bash scripts/setup.sh || { echo "[check] setup failed: nothing else can run" >&2; exit 1; }
PY="$REPO/.venv/bin/python"
export PATH="$REPO/.venv/bin:$PATH"
PY_SOURCES=(src test scripts/lanefollow $(ls scripts/* | grep -v -E '\.(sh)$') cfg)

step "lint (ruff)"
"$PY" -m ruff check --quiet "${PY_SOURCES[@]}" || failed+=("ruff")

step "Python 3.8 compatibility (vermin)"
# Core, nodes, CLI and cfg files must run on ROS Noetic's Python 3.8.
"$REPO/.venv/bin/vermin" --no-tips --violations --target=3.8- --eval-annotations --backport dataclasses \
  --exclude-regex '(^|/)\.(venv|ws)/' src scripts cfg test || failed+=("vermin")

step "rostest (catkin_make run_tests)"
(
  set +u
  source .ws/devel/setup.bash >/dev/null 2>&1
  cd .ws
  rm -rf build/test_results
  catkin_make run_tests -j1 -DPYTHON_EXECUTABLE="$PY" > run_tests.log 2>&1
  rc=$?
  grep -E "^(\[ROSTEST\]|SUMMARY| \* RESULT|FAILURE|ERROR)|rostest.*(PASS|FAIL)" run_tests.log | tail -40
  # --verbose prints the failing cases' messages and tracebacks (the summary alone does not say why)
  catkin_test_results --verbose build/test_results | grep -v -E '^(Skipping|Ignoring) ' | tail -80 || true
  catkin_test_results build/test_results > /dev/null || rc=1
  exit $rc
) || failed+=("rostest")

step "unit tests (pytest)"
PYTHONPATH="$REPO/src" "$PY" -m pytest -q -p no:cacheprovider test/unit
rc=$?
[ $rc -eq 0 ] || failed+=("pytest")

step "unit tests on Python 3.8 (ROS Noetic's Python; skipped without a 3.8 interpreter)"
# The ROS-free unit tests in .venv38 from requirements-noetic.txt (scripts/check_py38.sh finds the interpreter:
# $LF_PYTHON38, python3.8 on PATH, or ~/.pyenv/versions/3.8.*). torch has no CPU wheel for 3.8 on PyPI: the
# DeepLSD tests skip there, every other test runs.
bash "$REPO/scripts/check_py38.sh" || failed+=("pytest-py38")
if [ ${#failed[@]} -gt 0 ]; then
  echo "[check] FAILED: ${failed[*]}" >&2
  exit 1
fi
exit 0
