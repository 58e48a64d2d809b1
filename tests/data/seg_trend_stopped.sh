#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ's adaptive trend is kept only when its growth had stopped (organ.c, trend_stopped: its
# last pass added no more than a leak's share of the region). Issue 17: every seed >= 8 mm inside
# the organ reaches Dice >= 0.85. A spleen seed 8.0 mm deep of a numpy default_rng(83) draw at
# volume --spacing 3.5: its one-mean growth leaks through the hilum into the liver and the stomach,
# the cut keeps the spleen, and the trend grown outside the cut-off part widens its band pass by
# pass with the rim it takes in, walking into the tissue beside the spleen; still growing fast at
# its pass cap, it would pass the other tests (Dice 0.821); refused, stages 1-2 run again from the
# 10 mm seed ball, whose trend stopped and is kept (the report: adapted; Dice 0.8944, the cut
# region 0.8957).
# A liver seed of rng 41 at the same grid whose growth leaked too keeps its trend, which stopped.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
tp_check "volume --spacing 3.5" "$W" volume "$C" -o "$TP_TMP/ct3.5.nii.gz" --spacing 3.5 -q
for c in "spleen 1 112.79,-142.59,-772.50 1" "liver 5 -21.00,-182.63,-784.50 1"; do
  set -- $c
  tp_check "ct-organ $1 seed $3 at 3.5 mm" "$W" segment "$TP_TMP/ct3.5.nii.gz" -o "$TP_TMP/$1.nii.gz" \
    --profile ct-organ --seed-mm "$3" --report "$TP_TMP/$1.json" -q
  tp_check "$1: the trend's region kept: $4" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if int(g["adapted"]) == int(sys.argv[2]) else 1)' "$TP_TMP/$1.json" "$4"
  tp_check_dice "$1 seed $3 at 3.5 mm" "$R" "$2" "$TP_TMP/$1.nii.gz" 0.85
done
