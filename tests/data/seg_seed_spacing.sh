#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ from liver seeds in the darker perfusion territory, on the shared CT resampled to other
# slice spacings (issue 17: every seed >= 8 mm inside the organ reaches Dice >= 0.85 on every CT).
# The one-mean growth from such a seed leaks into the spleen and stomach and takes the brighter
# territory only as a lattice of voxels; the leak cut erases that lattice with the leak, and the
# adaptive growing outside what the cut took off must get the brighter territory back (organ.h,
# stage 1: the cut-off voxels in the gaps of the trend's region are added to it). Two seeds, 15.8
# and 12.4 mm deep, at volume --spacing 2.5 and 3 (Dice 0.71 and 0.64 from the one mean's cut
# region alone): the report shows the adaptive region kept with voxels given back, and Dice against
# TotalSegmentator's liver (label 5) through both geometries >= 0.85.
# A seed on a dark band inside the liver at 2 mm: one retry from a settled seed (below).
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
  tp_check_dice "liver seed $2 at $1 mm" "$R" 5 "$TP_TMP/l$1.nii.gz" 0.85
done
# a seed 11.8 mm deep on a dark band inside the liver (local means 8-70 HU within 3 mm, the
# parenchyma 100-110 HU around it), on the CT's own 2 mm slices: its first statistics span both,
# the growth floods 86 % of the body and is refused; ct-organ retries once from the most uniform
# voxel within 6 mm (seg.c, settle_seed), says so in the report, and reaches the liver
s="-22.95,-176.77,-776.50"
tp_check "ct-organ liver seed $s on a dark band (2 mm): retried, exit 0" "$W" segment "$C" -o "$TP_TMP/band.nii.gz" \
  --profile ct-organ --seed-mm "$s" --report "$TP_TMP/band.json" -q
tp_check "the report says the seed moved, why, and by at most 6 mm" "$TP_PY" -c 'import json,sys
r=json.load(open(sys.argv[1])); print(r.get("seed_retry"), r.get("seed_moved_mm"), r["seed_voxel"])
sys.exit(0 if r.get("seed_retry") == "the first growth flooded the body" and 0 < r["seed_moved_mm"] <= 6 else 1)' "$TP_TMP/band.json"
tp_check_dice "liver seed $s on a dark band" "$R" 5 "$TP_TMP/band.nii.gz" 0.85
# a seed that grows well is never moved: the deepest liver point's report has no retry
tp_check "ct-organ from the deepest liver point" "$W" segment "$C" -o "$TP_TMP/deep.nii.gz" \
  --profile ct-organ --seed-mm -89.36,-156.26,-784.50 --report "$TP_TMP/deep.json" -q
tp_check "no retry when the first growth is plausible" "$TP_PY" -c 'import json,sys
r=json.load(open(sys.argv[1])); sys.exit(0 if "seed_retry" not in r and "seed_moved_mm" not in r else 1)' "$TP_TMP/deep.json"
# the same seed at 3 mm: no neighbour of the seed voxel enters the first band (1 voxel); the retry's
# seed lies one voxel from the band, the LBF takes that rim voxel off, and the part nearest to the
# anchor is kept, not an error
tp_check "ct-organ liver seed $s on a dark band at 3 mm: retried, exit 0" "$W" segment "$TP_TMP/ct3.nii.gz" \
  -o "$TP_TMP/band3.nii.gz" --profile ct-organ --seed-mm "$s" --report "$TP_TMP/band3.json" -q
tp_check "3 mm: the report says the seed stopped at itself and moved" "$TP_PY" -c 'import json,sys
r=json.load(open(sys.argv[1])); sys.exit(0 if r.get("seed_retry") == "the first growth stopped at the seed" else 1)' "$TP_TMP/band3.json"
tp_check_dice "liver seed $s on a dark band at 3 mm" "$R" 5 "$TP_TMP/band3.nii.gz" 0.85
