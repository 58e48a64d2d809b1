#!/usr/bin/env bash
# The test driver. Runs, in order: every cmocka program in $TP_BUILD/tests (unit tier), then
# every executable script in tests/data and tests/integration (one test each; exit 0 = pass).
# An optional argument filters by substring of the test's path ("unit", "integration/ingest", ...).
# cmocka programs count each of their tests; a script counts once. Each test has a time limit
# (TP_TEST_TIMEOUT seconds, default 900). Output of failing tests is shown in full; passing
# ones get one line each. Final line: "N passed, N failed" (", N skipped" when some were skipped).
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

run_one() { # name, command...
  local name=$1; shift
  local log="$logdir/$(echo "$name" | tr '/ ' '__').log" start end rc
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
  passed=$((passed + np)); failed=$((failed + nf))
  times+=("$((end - start)) $name")
  if [ "$nf" -gt 0 ]; then
    failures+=("$name")
    printf 'FAIL %-50s (%ss, exit %s%s)\n' "$name" "$((end - start))" "$rc" \
      "$([ "$nsan" -gt 0 ] && echo ", $nsan sanitizer report(s)")"
    sed 's/^/    | /' "$log"
  else
    printf 'ok   %-50s (%ss, %s passed)\n' "$name" "$((end - start))" "$np"
  fi
}

match() { [ -z "$filter" ] || [[ "$1" == *"$filter"* ]]; }

# skip_if_no_data NAME SOURCE: true (and the test counted as skipped) when the shared data is missing
# and SOURCE says it needs it.
skip_if_no_data() {
  [ -n "$no_shared" ] && head -n 10 "$2" 2>/dev/null | grep -q 'needs: shared-data' || return 1
  skipped=$((skipped + 1))
  printf 'skip %-50s (needs the shared test data)\n' "$1"
}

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
    skip_if_no_data "$name" "$t" && continue
    case "$t" in
      *.py) run_one "$name" /usr/bin/python3 "$t" ;;
      *) run_one "$name" bash "$t" ;;
    esac
  done
fi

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
