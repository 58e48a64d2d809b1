#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# A short libFuzzer run (15 s) of the DICOM reader under ASan + UBSan, seeded from the shared data
# (tests/fuzz/run.sh; `make fuzz FUZZ_SECONDS=600` for a long run). Fails on any crash, leak,
# sanitizer report, timeout or out-of-memory input.
. "$(dirname "$0")/../lib.sh"
command -v clang++-14 > /dev/null || tp_fail "clang++-14 (libFuzzer) not installed"
TP_FUZZ_BUILD=$TP_BUILD/fuzz
rm -rf "$TP_FUZZ_BUILD/artifacts"
export TP_FUZZ_BUILD TP_SHARED
tp_check "fuzz_dcm: 15 s under ASan/UBSan without a finding" bash "$TP_ROOT/tests/fuzz/run.sh" 15 dcm
