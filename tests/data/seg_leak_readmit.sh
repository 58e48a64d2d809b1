#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ from liver seeds whose one-mean growth leaked (through the abdominal wall into the
# spleen and the stomach) and took the liver's brighter perfusion territory riddled with holes:
# that territory erodes like a thin part, falls off in the leak cut's scan at a radius above the
# leak's neck, and the largest cut takes it with the leak. The trend's region grown outside what
# the cut took off meets it along the liver's own cross-section, so it is readmitted to the
# trend's domain (organ.h, stage 1; the report's readmitted_voxels) and grown back. Issue 17:
# every seed >= 8 mm inside the organ reaches Dice >= 0.85. Two seeds of a numpy default_rng(101)
# draw (11.1 and 14.4 mm deep): at volume --spacing 3.5 and on every second slice of the CT (4 mm),
# Dice 0.766 and 0.821 with the cut-off territory excluded.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
tp_check "volume --spacing 3.5" "$W" volume "$C" -o "$TP_TMP/ct3.5.nii.gz" --spacing 3.5 -q
tp_check "volume" "$W" volume "$C" -o "$TP_TMP/ct2.nii.gz" -q
tp_check "every second slice" "$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" skip2 "$TP_TMP/ct2.nii.gz" "$TP_TMP/ct4.nii.gz"
for c in "3.5 -58.11,-103.53,-786.50" "4 -95.21,-88.88,-784.50"; do
  set -- $c
  tp_check "ct-organ liver seed $2 at $1 mm" "$W" segment "$TP_TMP/ct$1.nii.gz" -o "$TP_TMP/l$1.nii.gz" \
    --profile ct-organ --seed-mm "$2" --report "$TP_TMP/l$1.json" -q
  tp_check "$1 mm: a leak cut, the adaptive region kept with a cut-off part readmitted" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["adapted"] and g["readmitted_voxels"] > 0 else 1)' "$TP_TMP/l$1.json"
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" dice "$R" 5 "$TP_TMP/l$1.nii.gz")
  tp_log "liver seed $2 at $1 mm: Dice vs TotalSegmentator $d"
  tp_check "liver seed $2 at $1 mm: Dice $d >= 0.85" awk -v a="$d" 'BEGIN {exit !(a >= 0.85)}'
done
