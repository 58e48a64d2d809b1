#!/usr/bin/env bash
# A short libFuzzer run (15 s) of the REST API's pure parsers under ASan + UBSan
# (tests/fuzz/fuzz_http.c: route matching, Range, entity tags, dates, the study query's values, job
# bodies, bearer headers; `make fuzz FUZZ_TARGETS=http FUZZ_SECONDS=600` for a long run). Fails on any
# crash, leak, sanitizer report, failed check, timeout or out-of-memory input.
. "$(dirname "$0")/../lib.sh"
command -v clang-14 > /dev/null || tp_fail "clang-14 (libFuzzer) not installed"
TP_FUZZ_BUILD=$TP_BUILD/fuzz
export TP_FUZZ_BUILD
tp_check "fuzz_http: 15 s under ASan/UBSan without a finding" bash "$TP_ROOT/tests/fuzz/run.sh" 15 http
