#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ct-organ on coarse grids made from the 20-slice abdominal CT by `volume --spacing 5` and
# `--spacing 4.5` (trilinear, isotropic: 8 and 9 slices, voxels of 125 and 91 mm^3): the liver
# and the spleen from the point deepest inside TotalSegmentator's organ and spleen seeds 8-20 mm
# deep elsewhere, Dice against TotalSegmentator >= 0.85 each (the reference resampled to 5 mm and
# back reaches 0.947 and 0.938, so the grid allows it). What they exercise (rgrow.c): no
# local-mean box on a grid whose voxel is wider than the box (a box forced to one voxel is 15 mm
# wide at 5 mm), the seed's first statistics from at least 19 voxels, and the adaptive band from
# the region's interior (the partial-volume rim left out).
. "$(dirname "$0")/../lib.sh"
W=$TP_BIN/tetrapacs-worker
C=$TP_SHARED/ct-abdomen/dicom
R=$TP_SHARED/ct-abdomen/reference/totalsegmentator.nii.gz
for mm in 5 4.5; do
  tp_check "volume --spacing $mm" "$W" volume "$C" -o "$TP_TMP/ct$mm.nii.gz" --spacing "$mm" -q
done
lseed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$R" 5)
sseed=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" "$R" 1)
# organ label seed grid: the deepest points at 5 mm, two spleen seeds of bench-seg-seeds'
# default_rng(17) draw (8.3 and 18 mm deep) at 5 mm, a spleen seed at 4.5 mm
for c in "liver 5 $lseed 5" "spleen 1 $sseed 5" "spleen 1 69.82,-77.16,-784.50 5" \
         "spleen 1 88.38,-100.60,-788.50 5" "spleen 1 49.32,-105.48,-784.50 4.5"; do
  set -- $c
  tp_check "ct-organ $1 seed $3 at $4 mm" "$W" segment "$TP_TMP/ct$4.nii.gz" -o "$TP_TMP/s.nii.gz" \
    --profile ct-organ --seed-mm "$3" -q
  d=$("$TP_PY" "$TP_ROOT/tests/bench/seg_seed.py" --dice "$R" "$2" "$TP_TMP/s.nii.gz")
  tp_log "$1 seed $3 at $4 mm: Dice vs TotalSegmentator $d"
  tp_check "$1 seed $3 at $4 mm: Dice >= 0.85" awk -v a="$d" 'BEGIN {exit !(a >= 0.85)}'
done
