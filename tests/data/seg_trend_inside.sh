#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ after a leak whose trend was refused keeps the trend grown inside the first region's
# cut (organ.c, trend_inside), from the anchor's ball, not that cut region itself. Issue 17: never
# below region growing on the same series. On the shared CT's every second slice:
# - a liver seed of a numpy default_rng(101) draw (8 per organ, seed 3, 12.7 mm deep): its first
#   band (79 +- 72 HU) grows the liver with the diaphragm and the abdominal wall's muscle along the
#   dome, a broad contact no opening cuts; its trend outside the cut-off part takes the whole liver
#   and runs on into the fat (522 k voxels, refused). The cut region kept as it is (200 k voxels,
#   17 k of them muscle at about 55 HU) gave Dice 0.9092, stage 5 adding that muscle's layer
#   (region growing 0.9098); the trend inside it stops at the muscle (172 k voxels, as the liver's
#   other seeds): 0.9310, region growing 0.9255.
# - a liver seed in a 57 HU spot (its seed ball 57 +- 4 HU, the liver about it 62-65 HU, the
#   muscle beside the liver 35-50 HU): the trend inside the cut region grown from the seed's ball
#   kept the whole cut region (209 k voxels, 32 k outside the liver: muscle, the back's
#   autochthon) and stage 5 added the muscle's layer: 0.8789, region growing 0.8803; from the
#   anchor's ball (78 +- 6 HU) it keeps 173 k voxels: 0.9332, region growing 0.9278.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
tp_check "volume" "$W" volume "$C" -o "$TP_TMP/ct.nii.gz" -q
tp_check "every second slice" "$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" skip2 "$TP_TMP/ct.nii.gz" "$TP_TMP/ct4.nii.gz"
for S in -58.11,-103.53,-786.50 -105.96,-91.81,-782.50; do
  tp_check_vs_region "liver seed $S, every second slice" "$R" 5 "$TP_TMP/ct4.nii.gz" "$S" "$TP_TMP/s" 0.92
  tp_check "the trend inside the cut region kept, liver seed $S" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["trend_inside"] and not g["adapted"] and g["opened_voxels"] < 185000 else 1)' "$TP_TMP/s-lbf.json"
done
