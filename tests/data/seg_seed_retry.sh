#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ's seed retry and local means on coarse grids made from the shared CT (issue 17: every seed
# >= 8 mm inside the organ reaches Dice >= 0.85 on every CT), Dice against TotalSegmentator through
# both geometries.
# 1. A liver seed 11.8 mm deep on a fat band crossing the liver (a fissure, -40..50 HU on a 5 mm
#    grid, the parenchyma 100-110 HU on both sides), at volume --spacing 5: the first growth floods
#    the body, and on a 5 mm grid every candidate within 6 mm is one voxel from the band, so its
#    19-voxel ball (7 mm) still holds band voxels (4 of 19 from the best voxel beside the band). The
#    retry grows from the statistics of the ball's majority tissue (its local means within 3 robust
#    s.d. of their median: seg.c settle_seed, rgrow_seed_stats), not the whole ball's; it must
#    succeed (exit 0: its region closes around the seed given, on the fissure), say so in the
#    report, and reach the liver.
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
tp_check "volume --spacing 5" "$W" volume "$C" -o "$TP_TMP/ct5.nii.gz" --spacing 5 -q
s="-22.95,-176.77,-776.50"
tp_check "ct-organ liver seed $s on a fat band at 5 mm: retried, exit 0" "$W" segment "$TP_TMP/ct5.nii.gz" \
  -o "$TP_TMP/band5.nii.gz" --profile ct-organ --seed-mm "$s" --report "$TP_TMP/band5.json" -q
tp_check "5 mm: the report says the first growth flooded and the seed moved one voxel" "$TP_PY" -c 'import json,sys
r=json.load(open(sys.argv[1])); print(r.get("seed_retry"), r.get("seed_moved_mm"), r["seed_voxel"])
sys.exit(0 if r.get("seed_retry") == "the first growth flooded the body" and 0 < r["seed_moved_mm"] <= 6 else 1)' "$TP_TMP/band5.json"
tp_check_dice "liver seed $s on a fat band at 5 mm" "$R" 5 "$TP_TMP/band5.nii.gz" 0.85
