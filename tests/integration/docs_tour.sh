#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# docs_tour: the README's five-minute tour, run as written. The ```bash blocks between the
# "<!-- tour" and "<!-- end tour -->" markers of README.md are extracted and run in order as one
# script from the top of the checkout, with the variables the tour itself reads set to this test's
# own (free loopback ports, a temporary data and output directory, this build, $TP_SHARED's CT), so
# the README cannot drift from what works. The only addition is a trap that stops the tour's server
# if the script fails before its own `kill`. Then: exit 0, the health answer and the index after the
# push, each output file present, the mesh valid, the server stopped.
. "$(dirname "$0")/../lib.sh"

readme=${TP_TOUR_README:-$TP_ROOT/README.md}   # another file: to check that this test fails
script=$TP_TMP/tour.sh
out=$TP_TMP/out
awk '/^<!-- tour/ { on = 1; next } /^<!-- end tour -->/ { on = 0 }
     on && /^```bash$/ { code = 1; next } code && /^```$/ { code = 0; next } on && code' \
  "$readme" > "$TP_TMP/blocks.sh"
tp_check "README.md has a tour (bash blocks between its tour markers)" test -s "$TP_TMP/blocks.sh"
tp_log "tour: $(grep -c . "$TP_TMP/blocks.sh") lines of commands from README.md"
{
  echo 'trap '\''[ -n "${SERVER:-}" ] && kill "$SERVER" 2>/dev/null; true'\'' EXIT'
  cat "$TP_TMP/blocks.sh"
} > "$script"

# Each variable the tour reads with a default, set here; a new one in the README fails the test
# until it is set here too (so that the tour never writes into the checkout or uses fixed ports).
declare -A vars=(
  [BUILD]=$TP_BUILD [DATA]=$TP_TMP/var [OUT]=$out [CT]=$TP_SHARED/ct-abdomen/dicom
  [DICOM_PORT]=$(tp_free_port) [HTTP_PORT]=$(tp_free_port)
)
for v in $(grep -o '\${[A-Z_]*:-' "$TP_TMP/blocks.sh" | sed 's/^\${//; s/:-$//' | sort -u); do
  [ -n "${vars[$v]:-}" ] || tp_fail "the tour reads \$$v with a default; set it in $0"
done
envs=()
for v in "${!vars[@]}"; do envs+=("$v=${vars[$v]}"); done

cd "$TP_ROOT"
start=$(date +%s)
set +e
env "${envs[@]}" bash -euo pipefail "$script" > "$TP_TMP/tour.out" 2> "$TP_TMP/tour.err"
rc=$?
set -e
tp_log "tour ran in $(($(date +%s) - start)) s, exit $rc"
if [ "$rc" -ne 0 ]; then
  sed 's/^/  stdout | /' "$TP_TMP/tour.out" | cut -c1-300
  sed 's/^/  stderr | /' "$TP_TMP/tour.err"
  [ -f "$out/server.log" ] && sed 's/^/  server | /' "$out/server.log"
  tp_fail "the README's tour exits $rc"
fi

tp_check "health after the push counts the 20 instances" grep -q '"instances":20' "$TP_TMP/tour.out"
tp_check "the index lists the CT series with 20 instances" grep -Eq '^[0-9.]+\|CT\|(receiving|stable)\|20$' "$TP_TMP/tour.out"
tp_check "the data directory holds the 20 files" grep -qx '20' "$TP_TMP/tour.out"
for f in ct.nii.gz volume.json bone.nii.gz spleen.nii.gz spleen.off spleen.vtu server.log; do
  tp_check "the tour wrote $f" test -s "$out/$f"
done
tp_check "meshinfo found the spleen's mesh valid" grep -q '"command":"meshinfo",.*"valid":true' "$TP_TMP/tour.out"
tp_check "the server logged the association (20 stored)" grep -q 'stored=20 refused=0' "$out/server.log"
# The tour's own `kill` stops the server: no tetrapacsd on this test's port is left running (a
# job the stable series started, when the tour took over stable_age_s, gets shutdown_grace_s).
for i in $(seq 1 300); do
  pgrep -f "tetrapacsd .*--dicom-port ${vars[DICOM_PORT]} " > /dev/null || break
  sleep 0.2
done
tp_check "the tour's server has stopped" test "$i" -lt 300
tp_log "docs_tour: the README's tour works as written"
