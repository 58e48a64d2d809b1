#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ from a seed in a bright stripe of an unevenly enhancing spleen (organ.c: after a leak
# whose trend was refused, stages 1-2 again from a ball of the trend's radius). Issue 17: every
# seed at least 8 mm inside the organ at least 0.85 on every CT. A spleen seed of a numpy
# default_rng(223) draw (4 per organ, seed 2, 10.2 mm deep): its 5 mm seed ball (88 +- 11 HU) lies
# in the bright part of a spleen that enhances in stripes (the darker part about 73 HU); the one
# mean's band takes the spleen as a lattice, the smallest opening erases it (105 k -> 52 k voxels)
# as if it were a leak, the trend after it runs out of the spleen and is refused, and the trend
# inside the cut region keeps that remnant: Dice 0.5461 on the shared CT (region growing 0.5380),
# 0.4699 at volume --spacing 3 (0.4501). From the 10 mm ball the first growth takes the spleen
# (134 k voxels), no leak is cut, and the adaptive trend's region is kept: 0.9493 and 0.9091.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
S=118.65,-180.68,-794.50
tp_check "volume" "$W" volume "$C" -o "$TP_TMP/2mm.nii.gz" -q
tp_check "volume --spacing 3" "$W" volume "$C" -o "$TP_TMP/3mm.nii.gz" --spacing 3 -q
for g in "2mm 0.93" "3mm 0.88"; do
  set -- $g
  tp_check_vs_region "spleen seed $S, $1" "$R" 1 "$TP_TMP/$1.nii.gz" "$S" "$TP_TMP/$1" "$2"
  tp_check "the adaptive trend's region kept, $1" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["adapted"] and not g["trend_inside"] else 1)' "$TP_TMP/$1-lbf.json"
done
