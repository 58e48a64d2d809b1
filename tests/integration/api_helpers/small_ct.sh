# Sourced by the api_*.sh and service_*.sh tests (after tests/lib.sh): a small real CT series cut
# from the shared CT, for tests whose job only has to run the real worker on a real series (a
# ct-bone job on the whole shared CT remeshes ~128,000 surface triangles: ~50 s of CPU; on a
# 128 x 128 x 3 block ~3 s).
#
# tp_small_ct OUTDIR LEFT TOP WIDTH HEIGHT FIRST LAST [dcmodify -m arguments...]
#   OUTDIR/NNN.dcm: slices FIRST..LAST (the shared CT's file numbers, e.g. 009 011) clipped to the
#   WIDTH x HEIGHT pixels whose top left one is column LEFT, row TOP. Each file is the source slice
#   decoded (gdcmconv --raw: JPEG 2000 -> explicit VR little endian) and clipped (dcmscale
#   --clip-region, no scaling); the voxels are the source's own (HU through the same rescale),
#   the block is an exact sub-volume of the shared CT. dcmscale gives each file a new SOP Instance
#   UID but scales Pixel Spacing by 512 / WIDTH and keeps Image Position (Patient): both are set
#   back to the block's true geometry here (the shared CT is axial, orientation 1\0\0\0\1\0). All
#   files get one new Series Instance UID (2.25.<random>) and the extra dcmodify arguments (e.g.
#   -m "(0020,000d)=UID" -m "(0010,0020)=PAT_D"). Prints the Series Instance UID.
tp_small_ct() {
  local out=$1 left=$2 top=$3 w=$4 h=$5 first=$6 last=$7 i f b z x y sp uid
  shift 7
  local src=$TP_SHARED/ct-abdomen/dicom
  mkdir -p "$out"
  sp=$(tp_dcm_tag "$src/$first.dcm" 0028,0030)
  IFS='\' read -r x y z <<< "$(tp_dcm_tag "$src/$first.dcm" 0020,0032)"
  x=$("$TP_PY" -c 'import sys; x, y, s, l, t = map(float, sys.argv[1:]); print("%.8f\\%.8f" % (x + l * s, y + t * s))' \
      "$x" "$y" "${sp%%\\*}" "$left" "$top")
  uid=$("$TP_PY" -c 'import uuid; print("2.25.%d" % uuid.uuid4().int)')
  for ((i = 10#$first; i <= 10#$last; i++)); do
    b=$(printf '%03d' "$i")
    f=$src/$b.dcm
    [ -f "$f" ] || tp_fail "tp_small_ct: no $f"
    gdcmconv --raw "$f" "$out/raw.$b.dcm" || tp_fail "tp_small_ct: gdcmconv --raw $f"
    dcmscale -q --clip-region "$left" "$top" "$w" "$h" "$out/raw.$b.dcm" "$out/$b.dcm" || tp_fail "tp_small_ct: dcmscale $f"
    rm -f "$out/raw.$b.dcm"
    IFS='\' read -r _ _ z <<< "$(tp_dcm_tag "$f" 0020,0032)"
    dcmodify -q -nb -m "(0028,0030)=$sp" -m "(0020,0032)=$x\\$z" -m "(0020,000e)=$uid" "$@" "$out/$b.dcm" ||
      tp_fail "tp_small_ct: dcmodify $out/$b.dcm"
  done
  echo "$uid"
}
