#!/usr/bin/env bash
# Builds the libFuzzer harnesses with clang (ASan + UBSan) and runs each for N seconds
# (argument, or FUZZ_SECONDS, default 60 each), fuzz_dcm seeded from ../shared/data, fuzz_http
# from seeds written here. Exit 0 when no crash, leak, time-out or sanitizer report occurred.
# Build dir: $TP_FUZZ_BUILD (default build-fuzz). The second argument (or FUZZ_TARGETS) picks
# the harnesses: dcm, http or all (default).
#   bash tests/fuzz/run.sh 600 http   # a longer run of one harness by hand
# Harnesses: tests/fuzz/fuzz_dcm.cc -> worker/dicom/dcm.cc (DCMTK + OpenJPEG reader);
# tests/fuzz/fuzz_http.c -> the REST API's pure parsers (server/http.c routing, Range, ETags,
# dates; api_studies.c query values; job bodies through proto/jobspec.c; uid.c; auth.c's Bearer).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
SECS=${1:-${FUZZ_SECONDS:-60}}
TARGETS=${2:-${FUZZ_TARGETS:-all}}
case "$TARGETS" in dcm|http|all) ;; *) echo "run.sh: targets dcm, http or all, not $TARGETS" >&2; exit 2 ;; esac
B=${TP_FUZZ_BUILD:-build-fuzz}
SHARED=${TP_SHARED:-$ROOT/../shared/data}
CXX=${FUZZ_CXX:-clang++-14}
CC=${FUZZ_CC:-clang-14}
SAN="-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer"
DCMTK_LIBS="-ldcmjpls -ldcmtkcharls -ldcmjpeg -lijg8 -lijg12 -lijg16 -ldcmimage -ldcmimgle -ldcmdata -loflog -lofstd"
mkdir -p "$B/gen" "$B/obj"
sh proto/gen-errors.sh header < proto/errors.def > "$B/gen/tp_err_gen.h.tmp"
cmp -s "$B/gen/tp_err_gen.h.tmp" "$B/gen/tp_err_gen.h" 2>/dev/null && rm "$B/gen/tp_err_gen.h.tmp" || mv "$B/gen/tp_err_gen.h.tmp" "$B/gen/tp_err_gen.h"
FLAGS="-g -O1 -Iproto -Iworker/dicom -I$B/gen $SAN"
# flags changed since the last build: start over
echo "$CXX $FLAGS" | cmp -s - "$B/flags" || { rm -rf "$B/obj"; mkdir -p "$B/obj"; echo "$CXX $FLAGS" > "$B/flags"; }
# rebuild only what changed (the sanitized DCMTK adapter takes a while to compile)
build() { # out src compiler extra...
  local out=$1 src=$2 cc=$3; shift 3
  if [ ! -f "$out" ] || [ "$src" -nt "$out" ] || [ "$B/gen/tp_err_gen.h" -nt "$out" ] || [ worker/dicom/dcm.h -nt "$out" ]; then
    "$cc" $FLAGS "$@" -c "$src" -o "$out"
  fi
}
run_dcm() {
# coverage feedback comes from our code (the adapter); DCMTK and OpenJPEG are the system's
# uninstrumented libraries, so crashes in them are caught but their branches do not guide.
build "$B/obj/dcm.o" worker/dicom/dcm.cc "$CXX" -std=c++17 -Wno-deprecated-declarations -fsanitize=fuzzer-no-link
build "$B/obj/tp_err.o" proto/tp_err.c "$CC" -std=c11 -D_GNU_SOURCE -fsanitize=fuzzer-no-link
build "$B/obj/fuzz_dcm.o" tests/fuzz/fuzz_dcm.cc "$CXX" -std=c++17 -fsanitize=fuzzer
"$CXX" $SAN -fsanitize=fuzzer -o "$B/fuzz_dcm" "$B/obj/fuzz_dcm.o" "$B/obj/dcm.o" "$B/obj/tp_err.o" $DCMTK_LIBS -lopenjp2 -lz -lpthread

# Seeds from the shared data: small real files (a GE fMRI slice, the rows-mismatch MR slice,
# the mosaic with its Siemens CSA header) and the GE slice re-encoded here in every syntax the
# reader handles (implicit/big endian, RLE, JPEG lossless, JPEG-LS, JPEG 2000): small inputs keep
# the fuzzer fast while reaching every decoder.
SEEDS=$B/seeds
rm -rf "$SEEDS"
mkdir -p "$SEEDS" "$B/corpus" "$B/artifacts"
for GE in "$SHARED"/mr-ge-table/In/GE/*/02*/*; do break; done
cp "$GE" "$SEEDS/ge.dcm"
cp "$SHARED/mr-brain/bad-input/rows-mismatch.dcm" "$SEEDS/rows-mismatch.dcm"
cp "$SHARED/dicom-ts/In/1.dcm" "$SEEDS/mosaic.dcm"
dcmconv -q +ti "$GE" "$SEEDS/ge-implicit.dcm" || true
dcmconv -q +tb "$GE" "$SEEDS/ge-bigendian.dcm" || true
dcmcrle -q "$GE" "$SEEDS/ge-rle.dcm" || true
dcmcjpeg -q +e1 "$GE" "$SEEDS/ge-jpeg.dcm" || true
dcmcjpls -q "$GE" "$SEEDS/ge-jpegls.dcm" || true
gdcmconv --j2k "$GE" "$SEEDS/ge-j2k.dcm" || true
echo "fuzz_dcm: $(ls "$SEEDS" | wc -l) seeds, ${SECS}s"
ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 UBSAN_OPTIONS=print_stacktrace=1 \
  "$B/fuzz_dcm" -max_total_time="$SECS" -max_len=400000 -rss_limit_mb=1536 -malloc_limit_mb=1024 \
  -timeout=20 -artifact_prefix="$B/artifacts/" -print_final_stats=1 "$B/corpus" "$SEEDS" 2>&1 | tail -n 25
rc=${PIPESTATUS[0]}
if ls "$B"/artifacts/crash-* "$B"/artifacts/leak-* "$B"/artifacts/timeout-* "$B"/artifacts/oom-* >/dev/null 2>&1; then
  echo "fuzz_dcm: artifacts in $B/artifacts:"; ls "$B/artifacts"
  return 1
fi
return "$rc"
}

# fuzz_http: the server's C modules (all but main.c and srv.c, which start the daemon) and proto/,
# instrumented; server/ by -iquote so that server/sched.h cannot shadow <sched.h>.
run_http() {
mkdir -p "$B/obj/http" "$B/http-corpus" "$B/http-artifacts"
local objs=() f o
for f in server/*.c proto/*.c; do
  case $f in server/main.c|server/srv.c) continue ;; esac
  o=$B/obj/http/$(echo "${f%.c}" | tr / _).o
  if [ ! -f "$o" ] || [ "$f" -nt "$o" ] || [ "$B/gen/tp_err_gen.h" -nt "$o" ] ||
     [ -n "$(find server proto -name '*.h' -newer "$o" 2>/dev/null | head -n1)" ]; then
    "$CC" $FLAGS -std=c11 -D_GNU_SOURCE -iquote server -fsanitize=fuzzer-no-link -c "$f" -o "$o"
  fi
  objs+=("$o")
done
"$CC" $FLAGS -std=c11 -D_GNU_SOURCE -iquote server -fsanitize=fuzzer -c tests/fuzz/fuzz_http.c -o "$B/obj/http/fuzz_http.o"
"$CC" $SAN -fsanitize=fuzzer -o "$B/fuzz_http" "$B/obj/http/fuzz_http.o" "${objs[@]}" \
  -lsqlite3 -lmicrohttpd -lcjson -luv -lz -lcrypto -lm -lpthread
# seeds: the first byte picks the parser (fuzz_http.c), a NUL separates two strings
local S=$B/http-seeds
rm -rf "$S"; mkdir -p "$S"
local i=0 seed
while IFS= read -r seed; do
  printf "$seed" > "$S/seed-$i"; i=$((i + 1))
done <<'SEEDS'
\000/api/v1/series/1.2.840.113619.2.55/mask
\000/api/v1/jobs/17
\000/api/v1/studies/1.2.3/series
\001bytes=0-99\0001000
\001bytes=-500\00015863551
\001bytes = 100-\000100
\002W/"abc", "def"\000def
\002*\000x
\003Sun, 06 Nov 1994 08:49:37 GMT
\003Sunday, 06-Nov-94 08:49:37 GMT
\003Sun Nov  6 08:49:37 1994
\004DOE^J*\00016
\00420200101-20201231
\004CT\\MR?[x]_\000600
\005{"profile": "ct-organ", "params": {"seed_mm": [57.13, -104.5, -784.5], "mesh": {"edge_mm": 0}}}
\005{"profile": "ct-bone", "params": {"method": "otsu", "lbf": {"sigma": 3, "coarse": false}}}
\005{"profile": "generic", "params": null}
\006Bearer tp_AbCdEf0123-_~+/==
\0061.2.840.10008.1.2.4.90
SEEDS
echo "fuzz_http: $i seeds, ${SECS}s"
ASAN_OPTIONS=detect_leaks=1:allocator_may_return_null=1 UBSAN_OPTIONS=print_stacktrace=1 \
  "$B/fuzz_http" -max_total_time="$SECS" -max_len=4096 -rss_limit_mb=1536 -timeout=10 \
  -artifact_prefix="$B/http-artifacts/" -print_final_stats=1 "$B/http-corpus" "$S" 2>&1 | grep -v '^"\|^#' | tail -n 12
local rc=${PIPESTATUS[0]}
if ls "$B"/http-artifacts/crash-* "$B"/http-artifacts/leak-* "$B"/http-artifacts/timeout-* "$B"/http-artifacts/oom-* >/dev/null 2>&1; then
  echo "fuzz_http: artifacts in $B/http-artifacts:"; ls "$B/http-artifacts"
  return 1
fi
return "$rc"
}

rc=0
if [ "$TARGETS" != http ]; then run_dcm || rc=1; fi
if [ "$TARGETS" != dcm ]; then run_http || rc=1; fi
exit "$rc"
