#!/usr/bin/env bash
# Builds the libFuzzer harnesses with clang (ASan + UBSan) and runs each for N seconds
# (argument, or FUZZ_SECONDS, default 60), seeded from ../shared/data. Exit 0 when no crash, leak
# or sanitizer report occurred. Build dir: $TP_FUZZ_BUILD (default build-fuzz).
#   bash tests/fuzz/run.sh 600      # a longer run by hand
# Harness: tests/fuzz/fuzz_dcm.cc -> worker/dicom/dcm.cc (DCMTK + OpenJPEG reader).
set -euo pipefail
cd "$(dirname "$0")/../.."
ROOT=$PWD
SECS=${1:-${FUZZ_SECONDS:-60}}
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
  exit 1
fi
exit "$rc"
