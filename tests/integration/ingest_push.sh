#!/usr/bin/env bash
# needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this test without it)
# ingest_push: push real studies to tetrapacsd with DCMTK's storescu, each file in its own transfer
# syntax (the JPEG 2000 CT, the uncompressed MR brain, the 9-syntax dicom-ts set), and check the
# result: one index row per instance with the file's own transfer syntax, rows/columns/position, a
# stored file whose dataset equals the one sent (pixel data included) and whose content hash (XXH3-128) is indexed,
# the health counts, the stored datasets byte for byte what storescp --bit-preserving receives from
# the same pushes, an empty tmp/, an instance whose header is longer than the receiver's in-memory
# copy of it (parsed from the file then), and series that turn stable after --stable-age-s and reopen when
# a late instance arrives.
set -euo pipefail
. "$(dirname "$0")/../lib.sh"

DATA=$TP_TMP/data
tp_start_server "$DATA" --stable-age-s 1
P=$TP_DICOM_PORT
CT=$TP_SHARED/ct-abdomen/dicom
MR=$TP_SHARED/mr-brain/dicom
TS=$TP_SHARED/dicom-ts/In

tp_check "echoscu gets an answer" echoscu -aec TETRAPACS 127.0.0.1 "$P"

tp_check "storescu -xv pushes the JPEG 2000 CT" storescu -xv -aec TETRAPACS 127.0.0.1 "$P" "$CT"/*.dcm
tp_check "storescu pushes the uncompressed MR" storescu -aec TETRAPACS 127.0.0.1 "$P" "$MR"/*.dcm

# dicom-ts: one presentation context per syntax, each proposing only that syntax, so that storescu
# finds a context in the file's own syntax and sends it unconverted.
cfg=$TP_TMP/storescu-ts.cfg
{
  echo '[[TransferSyntaxes]]'
  n=0
  for ts in 1.2.840.10008.1.2.1 1.2.840.10008.1.2 1.2.840.10008.1.2.2 1.2.840.10008.1.2.5 \
            1.2.840.10008.1.2.4.70 1.2.840.10008.1.2.4.80 1.2.840.10008.1.2.4.90; do
    n=$((n + 1)); echo "[TS$n]"; echo "TransferSyntax1 = $ts"
  done
  echo '[[PresentationContexts]]'
  echo '[AllSyntaxes]'
  for i in $(seq 1 $n); do echo "PresentationContext$i = MRImageStorage\\TS$i"; done
  echo '[[Profiles]]'
  echo '[EachOwnSyntax]'
  echo 'PresentationContexts = AllSyntaxes'
} > "$cfg"
tp_check "storescu -xf pushes dicom-ts/In in 9 files' own syntaxes" \
  storescu -xf "$cfg" EachOwnSyntax -aec TETRAPACS 127.0.0.1 "$P" "$TS"/*.dcm

# Every file sent has its row (syntax, rows, columns, position) and a stored copy with the same
# dataset. One dcmdump per side for all files (dcm_compare.py), one query for all rows.
CMP=$TP_INGEST_HELPERS/dcm_compare.py
"$TP_PY" "$CMP" --tags "$CT"/*.dcm "$MR"/*.dcm "$TS"/*.dcm > "$TP_TMP/sent.tags"
declare -A ROW=()
while IFS='|' read -r sop r_ts r_rows r_cols r_pos r_path; do
  ROW[$sop]="$r_ts $r_rows $r_cols ${r_pos:--} $r_path"
done < <(tp_sql "$DATA" "SELECT sop_uid, transfer_syntax_uid, rows, columns, coalesce(image_position,''), path FROM instances")
n_files=0
: > "$TP_TMP/pairs"
while read -r f sop ts rows cols pos; do
  n_files=$((n_files + 1))
  [ -n "${ROW[$sop]:-}" ] || tp_fail "$f: no index row for SOP $sop"
  read -r r_ts r_rows r_cols r_pos r_path <<< "${ROW[$sop]}"
  [ "$r_ts" = "$ts" ] || tp_fail "$f: transfer_syntax_uid $r_ts, file has $ts"
  [ "$r_rows" = "$rows" ] || tp_fail "$f: rows $r_rows, file has $rows"
  [ "$r_cols" = "$cols" ] || tp_fail "$f: columns $r_cols, file has $cols"
  [ "$r_pos" = "$pos" ] || tp_fail "$f: image_position '$r_pos', file has '$pos'"
  [ -f "$DATA/$r_path" ] || tp_fail "$f: stored file $r_path missing"
  echo "$f $DATA/$r_path" >> "$TP_TMP/pairs"
done < "$TP_TMP/sent.tags"
[ $n_files = 171 ] || tp_fail "read tags of $n_files files, expected 171"
tp_check "each stored dataset (and its transfer syntax) equals the one sent" "$TP_PY" "$CMP" "$TP_TMP/pairs"
# The comparison can fail: a stored file paired with the wrong original is told apart.
echo "$CT/001.dcm $DATA/${ROW[$(tp_dcm_tag "$CT/002.dcm" 0008,0018)]##* }" > "$TP_TMP/wrong"
"$TP_PY" "$CMP" "$TP_TMP/wrong" > /dev/null && tp_fail "dcm_compare finds two different slices equal"
tp_log "ok: $n_files files each indexed with their own syntax, rows, columns, position and equal datasets"

# Counts: index and health.
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM instances')" = "$n_files" ] || tp_fail "instances count is not $n_files"
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM series')" = 3 ] || tp_fail "series count is not 3"
[ "$(tp_sql "$DATA" 'SELECT count(*) FROM studies')" = 3 ] || tp_fail "studies count is not 3"
[ "$(tp_sql "$DATA" "SELECT instance_count FROM series WHERE series_uid = '$(tp_dcm_tag "$CT/001.dcm" 0020,000e)'")" = 20 ] ||
  tp_fail "CT series instance_count is not 20"
[ "$(tp_health_field instances)" = "$n_files" ] || tp_fail "health instances is not $n_files"
[ "$(tp_health_field series)" = 3 ] || tp_fail "health series is not 3"
[ "$(tp_health_field studies)" = 3 ] || tp_fail "health studies is not 3"
[ "$(tp_health_field status)" = ok ] || tp_fail "health status is not ok"
[ "$(tp_health_field aet)" = TETRAPACS ] || tp_fail "health aet is not TETRAPACS"
tp_log "ok: index and /api/v1/health count $n_files instances, 3 series, 3 studies"

tp_check "hashes, sizes, paths consistent; no orphan; tmp/ empty" tp_check_store "$DATA"

# Bit-preserving: the same pushes to DCMTK's `storescp --bit-preserving` record the bytes that were on
# the wire; each dataset tetrapacsd stored must be those bytes exactly (dataset_bytes.py).
REF=$TP_TMP/storescp-bp
mkdir -p "$REF"
RP=$(tp_free_port)
TCP_NODELAY=1 storescp +B +xa -aet STORESCP -od "$REF" "$RP" > "$TP_TMP/storescp.log" 2>&1 &
TP_PIDS+=($!)
for _ in $(seq 100); do echoscu -aec STORESCP 127.0.0.1 "$RP" 2> /dev/null && break; sleep 0.1; done
storescu -xv -aec STORESCP 127.0.0.1 "$RP" "$CT"/*.dcm
mr=("$MR"/*.dcm)
storescu -aec STORESCP 127.0.0.1 "$RP" "${mr[@]:0:20}"   # storescp is stalled ~40 ms per instance
storescu -xf "$cfg" EachOwnSyntax -aec STORESCP 127.0.0.1 "$RP" "$TS"/*.dcm
[ "$(ls "$REF" | wc -l)" = 49 ] || tp_fail "storescp --bit-preserving received $(ls "$REF" | wc -l) of 49 files"
tp_check "each stored dataset is byte for byte the one received" "$TP_PY" "$TP_INGEST_HELPERS/dataset_bytes.py" "$DATA" "$REF"
# ... and it can fail: one byte changed near the end of a received dataset is found.
mkdir -p "$TP_TMP/ref-changed"
one=$(ls "$REF" | head -n1)
cp "$REF/$one" "$TP_TMP/ref-changed/"
"$TP_PY" -c 'import sys; p = sys.argv[1]; b = bytearray(open(p, "rb").read()); b[-3] ^= 1; open(p, "wb").write(b)' \
  "$TP_TMP/ref-changed/$one"
"$TP_PY" "$TP_INGEST_HELPERS/dataset_bytes.py" "$DATA" "$TP_TMP/ref-changed" > /dev/null &&
  tp_fail "dataset_bytes finds a changed dataset identical"

# A header longer than the 64 KiB the receiver keeps in memory to parse it (a 70 KB OB value before
# the pixel data): parsed from the file instead; indexed with the right attributes, stored equal.
big=$TP_TMP/bigheader.dcm
head -c 70000 /dev/urandom > "$TP_TMP/blob.bin"
cp "$MR/0001.dcm" "$big" && chmod u+w "$big" && dcmodify -q -nb -gin -if "(0042,0011)=$TP_TMP/blob.bin" "$big"
tp_check "the instance with a 70 KB header is stored" storescu -aec TETRAPACS 127.0.0.1 "$P" "$big"
big_sop=$(tp_dcm_tag "$big" 0008,0018)
row=$(tp_sql "$DATA" "SELECT rows, columns, coalesce(image_position,''), path FROM instances WHERE sop_uid = '$big_sop'")
[ "${row%|*}" = "$(tp_dcm_tag "$big" 0028,0010)|$(tp_dcm_tag "$big" 0028,0011)|$(tp_dcm_tag "$big" 0020,0032)" ] ||
  tp_fail "the 70 KB-header instance is indexed as '$row'"
echo "$big $DATA/${row##*|}" > "$TP_TMP/pair-big"
tp_check "its stored dataset equals the one sent" "$TP_PY" "$CMP" "$TP_TMP/pair-big"

# Stable-series detection: with --stable-age-s 1, all three series turn stable within a few seconds.
all_stable() { [ "$(tp_sql "$DATA" "SELECT count(*) FROM series WHERE state = 'stable' AND stable_at IS NOT NULL")" = 3 ]; }
tp_check "all 3 series stable within 10 s of the last instance" tp_wait_for 10 all_stable

# A late instance (a CT slice with a new SOP Instance UID) reopens its series.
ct_series=$(tp_dcm_tag "$CT/001.dcm" 0020,000e)
late=$TP_TMP/late.dcm
cp "$CT/001.dcm" "$late" && chmod u+w "$late" && dcmodify -q -nb -gin "$late"
before=$(tp_sql "$DATA" "SELECT last_instance_at FROM series WHERE series_uid = '$ct_series'")
tp_check "the late instance is stored" storescu -xv -aec TETRAPACS 127.0.0.1 "$P" "$late"
st=$(tp_sql "$DATA" "SELECT state, stable_at IS NULL, last_instance_at > $before, instance_count FROM series WHERE series_uid = '$ct_series'")
[ "$st" = "receiving|1|1|21" ] || tp_fail "after a late instance the CT series is '$st' (state|stable_at IS NULL|last_instance_at advanced|count), expected receiving|1|1|21"
tp_log "ok: a late instance reopened the stable series"
ct_stable() { [ "$(tp_sql "$DATA" "SELECT state FROM series WHERE series_uid = '$ct_series'")" = stable ]; }
tp_check "the reopened series turns stable again" tp_wait_for 10 ct_stable

tp_stop_server_checked
tp_check "store consistent after a clean stop" tp_check_store "$DATA"
tp_log "PASS ingest_push"
