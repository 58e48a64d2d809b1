#!/usr/bin/env bash
# The test driver. Runs, tier after tier: every cmocka program in $TP_BUILD/tests (unit tier), then
# every executable script in tests/data and tests/integration (one test each; exit 0 = pass).
# An optional argument filters by substring of the test's path ("unit", "integration/ingest", ...).
# cmocka programs count each of their tests; a script counts once. Each test has a time limit
# (TP_TEST_TIMEOUT seconds, default 900). Output of failing tests is shown in full; passing
# ones get one line each. Final line: "N passed, N failed" (", N skipped" when some were skipped).
# The unit and data tiers run TP_TEST_JOBS tests at once (default 2), the integration tier one at a
# time (docs/testing.md says why).
# Tests that read the shared test data say so with a line "needs: shared-data" (a comment) in the
# first 10 lines of their file (tests/unit/NAME.c for a cmocka program). When $TP_SHARED does not
# exist, the driver says so once, before anything runs, and counts each such test (a program or a
# script) as one skipped, not run, instead of letting it fail.
# TP_SANITIZE=1 (make sanitize): ASan/UBSan/LSan reports of every process a test starts (the
# background server included, whose exit status no test sees) go to per-test files; any report fails
# the test and is shown. TP_VALGRIND=1 (make valgrind): the cmocka programs under valgrind only.
# Before the final line: the run's wall time and its five slowest tests (docs/testing.md says where
# the suite's time goes).
set -u
cd "$(dirname "$0")/.."
export TP_ROOT=$PWD
export TP_BUILD=${TP_BUILD:-build}
export TP_SHARED=${TP_SHARED:-$TP_ROOT/../shared/data}
# the mesher's invariant checks (worker/mesh/dt3.h) are on in every test run
export TP_CHECK=${TP_CHECK:-1}
filter=${1:-}
limit=${TP_TEST_TIMEOUT:-900}
passed=0 failed=0 skipped=0
failures=()
times=()   # "SECONDS NAME" of each test run, for the slowest-tests line
suite_start=$(date +%s)
no_shared=
if [ ! -d "$TP_SHARED" ]; then
  no_shared=1
  echo "test data missing: $TP_SHARED does not exist (expected: the shared data set at ../shared/data" \
       "beside the checkout, or TP_SHARED=DIR); the tests that need it are skipped, not run"
fi
logdir=$(mktemp -d /tmp/tp-test-logs.XXXXXX)

logof() { echo "$logdir/$(echo "$1" | tr '/ ' '__').log"; }

# exec_one NAME COMMAND...: runs one test; its counts go to NAME's .res file, read by report_one
exec_one() {
  local name=$1; shift
  local log start end rc
  log=$(logof "$name")
  local sandir="" nsan=0 r
  local senv=()
  if [ -n "${TP_SANITIZE:-}" ]; then
    sandir="${log%.log}.san"
    mkdir -p "$sandir"
    # UBSan's own message ignores log_path in an ASan+UBSan build (it stays on the process's
    # stderr); aborting makes ASan's SIGABRT handler write a report, with the __ubsan_handle_*
    # frame and the offending file:line, to the file.
    senv=(env "ASAN_OPTIONS=${ASAN_OPTIONS:+$ASAN_OPTIONS:}handle_abort=1:log_path=$sandir/san"
              "UBSAN_OPTIONS=${UBSAN_OPTIONS:+$UBSAN_OPTIONS:}abort_on_error=1:log_path=$sandir/san")
  fi
  start=$(date +%s)
  timeout --signal=TERM --kill-after=20 "$limit" "${senv[@]}" "$@" > "$log" 2>&1 < /dev/null
  rc=$?
  end=$(date +%s)
  if [ -n "$sandir" ]; then
    for r in "$sandir"/*; do
      [ -s "$r" ] || continue
      nsan=$((nsan + 1))
      { echo "==== sanitizer report $(basename "$r") ===="; cat "$r"; } >> "$log"
    done
  fi
  # cmocka prints "[  PASSED  ] N test(s)." and "[  FAILED  ] N test(s), listed below:"
  local np nf
  np=$(sed -n 's/^\[  PASSED  \] \([0-9]*\) test.*/\1/p' "$log" | tail -n1)
  nf=$(sed -n 's/^\[  FAILED  \] \([0-9]*\) test(s), listed below.*/\1/p' "$log" | tail -n1)
  if [ -n "$np" ] || [ -n "$nf" ]; then
    np=${np:-0}; nf=${nf:-0}
    if [ "$rc" -ne 0 ] && [ "$nf" -eq 0 ]; then nf=1; fi   # crashed after its last report
  else
    if [ "$rc" -eq 0 ]; then np=1 nf=0; else np=0 nf=1; fi
  fi
  if [ "$nsan" -gt 0 ] && [ "$nf" -eq 0 ]; then   # a report from any process fails the test
    nf=1; [ "$np" -gt 0 ] && np=$((np - 1))
  fi
  echo "$np $nf $((end - start)) $rc $nsan" > "${log%.log}.res"
}

# report_one NAME: counts a finished test and prints its line (a failing one's whole output)
report_one() {
  local name=$1 log np nf secs rc nsan
  log=$(logof "$name")
  read -r np nf secs rc nsan < "${log%.log}.res"
  passed=$((passed + np)); failed=$((failed + nf))
  times+=("$secs $name")
  if [ "$nf" -gt 0 ]; then
    failures+=("$name")
    printf 'FAIL %-50s (%ss, exit %s%s)\n' "$name" "$secs" "$rc" \
      "$([ "$nsan" -gt 0 ] && echo ", $nsan sanitizer report(s)")"
    sed 's/^/    | /' "$log"
  else
    printf 'ok   %-50s (%ss, %s passed)\n' "$name" "$secs" "$np"
  fi
}

# run_one NAME COMMAND...: runs a test, at most $jobs at once (jobs=1: in order, one at a time);
# lines are printed as tests finish. drain waits for every running one.
declare -A running=()  # pid -> name
run_one() {
  local name=$1
  if [ "$jobs" -le 1 ]; then
    exec_one "$@"
    report_one "$name"
    return
  fi
  while [ ${#running[@]} -ge "$jobs" ]; do reap; done
  exec_one "$@" &
  running[$!]=$name
}
reap() {
  local pid
  wait -n -p pid "${!running[@]}" || true
  report_one "${running[$pid]}"
  unset "running[$pid]"
}
drain() { while [ ${#running[@]} -gt 0 ]; do reap; done; }

match() { [ -z "$filter" ] || [[ "$1" == *"$filter"* ]]; }

# skip_if_no_data NAME SOURCE: true (and the test counted as skipped) when the shared data is missing
# and SOURCE says it needs it.
skip_if_no_data() {
  [ -n "$no_shared" ] && head -n 10 "$2" 2>/dev/null | grep -q 'needs: shared-data' || return 1
  skipped=$((skipped + 1))
  printf 'skip %-50s (needs the shared test data)\n' "$1"
}

# The unit and data tiers are CPU work on files of their own (no server, no port, no timing): they
# run TP_TEST_JOBS at once (default 2; 1 under valgrind). The integration tier runs one test at a
# time: its tests time servers, kills and time-outs.
jobs=${TP_TEST_JOBS:-2}
[ -n "${TP_VALGRIND:-}" ] && jobs=1
for t in "$TP_BUILD"/tests/*; do
  [ -x "$t" ] && [ -f "$t" ] || continue
  name="unit/$(basename "$t")"
  match "$name" || continue
  skip_if_no_data "$name" "tests/unit/$(basename "$t").c" && continue
  if [ -n "${TP_VALGRIND:-}" ]; then
    run_one "$name" valgrind -q --error-exitcode=99 --leak-check=full "$t"
  else
    run_one "$name" "$t"
  fi
done
if [ -z "${TP_VALGRIND:-}" ]; then
  for t in tests/data/*.sh tests/data/*.py tests/integration/*.sh tests/integration/*.py; do
    [ -f "$t" ] || continue
    name=${t#tests/}
    match "$name" || continue
    case "$name" in integration/*) drain; jobs=1 ;; esac
    skip_if_no_data "$name" "$t" && continue
    case "$t" in
      *.py) run_one "$name" /usr/bin/python3 "$t" ;;
      *) run_one "$name" bash "$t" ;;
    esac
  done
fi
drain

if [ ${#failures[@]} -gt 0 ]; then
  echo "failed: ${failures[*]}"
fi
rm -rf "$logdir"
if [ ${#times[@]} -gt 0 ]; then
  echo "wall $(( $(date +%s) - suite_start )) s; slowest: $(printf '%s\n' "${times[@]}" | sort -rn | head -n 5 |
    awk '{printf "%s%s %ss", (NR > 1 ? ", " : ""), $2, $1}')"
fi
echo "$passed passed, $failed failed$([ "$skipped" -gt 0 ] && echo ", $skipped skipped")"
[ "$failed" -eq 0 ] && [ "$passed" -gt 0 ]
