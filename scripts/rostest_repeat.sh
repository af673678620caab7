#!/usr/bin/env bash
# Run rostests several times in a row, optionally on a loaded machine, and print a pass table.
#
#   scripts/rostest_repeat.sh [-n RUNS] [--load] [-o OUT_DIR] [NAME.test ...]
#
# Default: every test/rostest/*.test, 10 runs.  --load keeps every CPU core busy with a shell busy loop
# (one per core, `nproc`) for the whole run ("10 times in a row on a loaded machine"); the loops are
# ended when the script exits.  Each rostest run holds /tmp/lf_ros.lock (rostests share the master port).
# Logs go to OUT_DIR/run<i>/<name>.log; failing test cases and their first message line are listed after
# the table.  Exit status: 0 when every run of every file passed.
set -uo pipefail
# The whole script is one compound command: bash parses it completely before running it, so an edit of
# this file during a long run cannot derail the run in progress.
{
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
RUNS=10
LOAD=0
OUT="/tmp/lf_rostest_repeat"
TESTS=()
while [ $# -gt 0 ]; do
  case "$1" in
    -n) RUNS="$2"; shift 2 ;;
    --load) LOAD=1; shift ;;
    -o) OUT="$2"; shift 2 ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    -*) echo "rostest_repeat: unknown option $1" >&2; exit 2 ;;
    *) TESTS+=("$(basename "$1")"); shift ;;
  esac
done
case "$RUNS" in ''|*[!0-9]*|0) echo "rostest_repeat: -n needs a positive integer, got '$RUNS'" >&2; exit 2 ;; esac
cd "$REPO"
if [ ${#TESTS[@]} -eq 0 ]; then
  for t in test/rostest/*.test; do TESTS+=("$(basename "$t")"); done
fi
for t in "${TESTS[@]}"; do
  [ -f "test/rostest/$t" ] || { echo "rostest_repeat: no test/rostest/$t" >&2; exit 2; }
done
set +u
# shellcheck disable=SC1091
source .ws/devel/setup.bash || { echo "rostest_repeat: run scripts/setup.sh first" >&2; exit 2; }
set -u
export PATH="$REPO/.venv/bin:$PATH"

LOAD_PIDS=()
stop_load() {
  for p in "${LOAD_PIDS[@]}"; do kill "$p" 2>/dev/null; done
}
trap stop_load EXIT
if [ $LOAD -eq 1 ]; then
  for _ in $(seq "$(nproc)"); do
    sh -c 'while :; do :; done' &
    LOAD_PIDS+=($!)
  done
fi

mkdir -p "$OUT"
declare -A RESULT  # "<run>/<test>" -> PASS | FAIL
echo "rostest_repeat: ${#TESTS[@]} files x $RUNS runs; load: $([ $LOAD -eq 1 ] && echo "$(nproc) busy loops" || echo none); $(nproc) cores; logs in $OUT"
for run in $(seq "$RUNS"); do
  mkdir -p "$OUT/run$run"
  green=0
  for t in "${TESTS[@]}"; do
    log="$OUT/run$run/${t%.test}.log"
    start=$(date +%s)
    timeout 1200 flock /tmp/lf_ros.lock rostest lane_following "$t" > "$log" 2>&1
    rc=$?
    secs=$(( $(date +%s) - start ))
    if [ $rc -eq 0 ] && grep -q "RESULT: SUCCESS" "$log"; then
      RESULT["$run/$t"]=PASS; green=$((green + 1))
    else
      RESULT["$run/$t"]=FAIL
    fi
    printf '  run %d  %-28s %s  (%d s)\n' "$run" "$t" "${RESULT["$run/$t"]}" "$secs"
  done
  echo "run $run: $green/${#TESTS[@]} green"
done

echo
printf '%-28s' "test file"
for run in $(seq "$RUNS"); do printf ' %3s' "$run"; done
printf '   passed\n'
all=0
for t in "${TESTS[@]}"; do
  printf '%-28s' "$t"
  n=0
  for run in $(seq "$RUNS"); do
    if [ "${RESULT["$run/$t"]}" = PASS ]; then printf ' %3s' ok; n=$((n + 1)); else printf ' %3s' FAIL; fi
  done
  printf '   %d/%d\n' "$n" "$RUNS"
  [ $n -eq "$RUNS" ] || all=1
done
printf '%-28s' "green files per run"
for run in $(seq "$RUNS"); do
  g=0
  for t in "${TESTS[@]}"; do [ "${RESULT["$run/$t"]}" = PASS ] && g=$((g + 1)); done
  printf ' %3s' "$g"
done
printf '   (of %d)\n' "${#TESTS[@]}"

if [ $all -ne 0 ]; then
  echo
  echo "failures (test case, then its first message line):"
  for run in $(seq "$RUNS"); do
    for t in "${TESTS[@]}"; do
      [ "${RESULT["$run/$t"]}" = FAIL ] || continue
      log="$OUT/run$run/${t%.test}.log"
      echo "  run $run $t:"
      grep -A1 -E '\]\[(FAILURE|ERROR)\]' "$log" | grep -v -E '^--$' | sed 's/^/    /' | head -20
      grep -q -E '\]\[(FAILURE|ERROR)\]' "$log" || tail -3 "$log" | sed 's/^/    /'
    done
  done
fi
exit $all
}
