#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ from liver seeds in the darker perfusion territory, on the shared CT resampled to other
# slice spacings (issue 17: every seed >= 8 mm inside the organ reaches Dice >= 0.85 on every CT).
# The one-mean growth from such a seed leaks into the spleen and stomach and takes the brighter
# territory only as a lattice of voxels; the leak cut erases that lattice with the leak, and the
# adaptive growing outside what the cut took off must get the brighter territory back (organ.h,
# stage 1: the cut-off voxels in the gaps of the trend's region are added to it). Two seeds, 15.8
# and 12.4 mm deep, at volume --spacing 2.5 and 3 (Dice 0.71 and 0.64 when the adaptive region
# was refused): the report shows the adaptive region kept with voxels given back, and Dice against
# TotalSegmentator's liver (label 5) through both geometries >= 0.85.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
for c in "2.5 -68.85,-92.79,-788.50" "3 -126.46,-114.27,-776.50"; do
  set -- $c
  tp_check "volume --spacing $1" "$W" volume "$C" -o "$TP_TMP/ct$1.nii.gz" --spacing "$1" -q
  tp_check "ct-organ liver seed $2 at $1 mm" "$W" segment "$TP_TMP/ct$1.nii.gz" -o "$TP_TMP/l$1.nii.gz" \
    --profile ct-organ --seed-mm "$2" --report "$TP_TMP/l$1.json" -q
  tp_check "$1 mm: a leak cut, the adaptive region kept with cut-off voxels given back" "$TP_PY" -c 'import json,sys
g=json.load(open(sys.argv[1]))["organ"]; print(g)
sys.exit(0 if g["adapted"] and g["given_back_voxels"] > 0 and g["opened_voxels"] <= g["grown_voxels"] else 1)' "$TP_TMP/l$1.json"
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seeds.py" dice "$R" 5 "$TP_TMP/l$1.nii.gz")
  tp_log "liver seed $2 at $1 mm: Dice vs TotalSegmentator $d"
  tp_check "liver seed $2 at $1 mm: Dice $d >= 0.85" awk -v a="$d" 'BEGIN {exit !(a >= 0.85)}'
done
