#!/usr/bin/env bash
# make bench-mesh: the mesher side by side with TetGen (Debian `tetgen`), same inputs, same run.
#  1. Delaunay kernel alone: 1,000,000 uniform random points and a 100^3 grid (every cell's eight
#     corners cospherical), as TetGen .node files; tetrapacs through tests/tools/worker_dtbench.c,
#     TetGen as `tetgen -NEFV` (no -p: the Delaunay tetrahedralisation only). Times are CPU seconds
#     of the triangulation (TetGen's own "Delaunay seconds" is clock() CPU time), because the
#     machine is shared and wall time is noisy; wall times are printed too, and their ratio.
#     Memory: the kernel's peak resident set above the process's before the triangulation, per
#     tetrahedron (the bar's "bytes per tetrahedron"), and the whole process's peak per tetrahedron.
#  2. Surfaces: ../shared/data/surfaces/* and surfaces made from the shared masks (liver, spleen,
#     through `tetrapacs-worker mesh --surface-out`), each meshed by
#     `tetrapacs-worker tetra` (defaults) and `tetgen -pq1.414/18 -NEFV` from the same OFF:
#     success, wall time, tetrahedra, dihedral range, ratios, tetrapacs' peak RSS above the
#     process's baseline (tetra on a 12-triangle cube) per tetrahedron.
#  3. Masks end to end: `tetrapacs-worker mesh MASK --profile P` (everything from the mask to the
#     VTU) against `tetgen -pq1.414/18` on the marching-tetrahedra surface of the same cleaned mask
#     (written by `mesh --edge-mm 0 --surface-out`, untimed), wall times and their ratio: the
#     TotalSegmentator liver and spleen (ct-organ) and the shared CT's ct-bone mask (made here by
#     volume and segment; its TetGen run takes minutes). BENCH_MASKS adds rows:
#     "name:/path/mask.nii.gz:label:profile"; BENCH_MASKS_ONLY=1 runs those rows alone.
# Environment: TP_BUILD (build dir), TP_SHARED, BENCH_QUICK=1 (skip the full-size surfaces and use
# 200k points / a 60^3 grid), BENCH_TIMEOUT (seconds per run, default 900), BENCH_TG_CAP=F (a mask's
# TetGen run stops at F times that mask's mesh wall: rows of minutes), BENCH_PART=kernel (the
# Delaunay kernel table only) or masks (the masks end to end only).
set -uo pipefail
cd "$(dirname "$0")/../.."
TP_BUILD=${TP_BUILD:-build}
TP_SHARED=${TP_SHARED:-$PWD/../shared/data}
W=$TP_BUILD/bin/tetrapacs-worker
DTB=$TP_BUILD/tools/worker_dtbench
TO=${BENCH_TIMEOUT:-900}
for x in "$W" "$DTB"; do [ -x "$x" ] || { echo "bench-mesh: $x missing (make all)"; exit 1; }; done
command -v tetgen >/dev/null || { echo "bench-mesh: tetgen not installed (deploy/install-deps.sh)"; exit 1; }
T=$(mktemp -d /tmp/tp-bench-mesh.XXXXXX)
trap 'rm -rf "$T"' EXIT
NPTS=1000000 GRID=100
if [ -n "${BENCH_QUICK:-}" ]; then NPTS=200000 GRID=60; fi

echo "bench-mesh $(date -u '+%Y-%m-%d %H:%M UTC') on $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $(tetgen -h 2>/dev/null | head -1 || true)"
echo
echo "Delaunay kernel (CPU seconds of the triangulation; wall in brackets; B/tet: the kernel's peak"
echo "resident memory above the process before it, and in brackets the whole process's peak, per tet)"
printf '%-22s %10s %16s %16s %8s %8s %12s\n' input tets tetrapacs tetgen speedup wall-x B/tet
kernel() { # name kind n
  local f=$T/$1.node
  "$DTB" gen "$2" "$3" "$f" || return
  local o tg tw ow
  /usr/bin/time -f '%e' -o "$T/time.txt" "$DTB" run "$f" > "$T/o.txt"
  ow=$(tail -1 "$T/time.txt")
  o=$(cat "$T/o.txt")
  /usr/bin/time -f '%e' -o "$T/time.txt" timeout "$TO" tetgen -NEFV "$f" > "$T/tg.txt" 2>&1
  tw=$(tail -1 "$T/time.txt")
  tg=$(sed -n 's/^Delaunay seconds: *//p' "$T/tg.txt")
  local tets cpu rss kb
  tets=$(echo "$o" | sed -n 's/.* tets \([0-9]*\) .*/\1/p')
  cpu=$(echo "$o" | sed -n 's/.* cpu \([0-9.]*\) .*/\1/p')
  rss=$(echo "$o" | sed -n 's/.* rss \([0-9]*\) .*/\1/p')
  kb=$(echo "$o" | sed -n 's/.* kernel_bytes \([0-9-]*\) .*/\1/p')
  # speedup: TetGen's Delaunay CPU seconds / ours; wall-x: the same for the whole runs' wall
  # times (reading the .node file included on both sides)
  printf '%-22s %10s %16s %16s %8s %8s %12s\n' "$1" "$tets" "$cpu [${ow}]" "${tg:-fail} [${tw}]" \
    "$(awk -v a="$cpu" -v b="${tg:-0}" 'BEGIN{ if (a > 0 && b > 0) printf "%.2fx", b / a; else print "-" }')" \
    "$(awk -v a="$ow" -v b="${tw:-0}" -v ok="${tg:-}" 'BEGIN{ if (ok != "" && a > 0 && b > 0) printf "%.2fx", b / a; else print "-" }')" \
    "$(awk -v k="${kb:--1}" -v r="$rss" -v t="$tets" 'BEGIN{ if (t > 0 && k >= 0) printf "%.0f [%.0f]", k / t, r / t; else if (t > 0) printf "- [%.0f]", r / t; else print "-" }')"
  rm -f "$f"
}
if [ "${BENCH_PART:-}" != masks ]; then
kernel "random-$NPTS" random "$NPTS"
kernel "grid-${GRID}^3" grid "$GRID"
fi
[ "${BENCH_PART:-}" = kernel ] && exit 0

echo
# the process's own resident memory (libraries, DCMTK's dictionaries): the peak RSS of `tetra` on
# a cube of 12 triangles; B/tet below is (peak RSS - this baseline) / tetrahedra
printf 'OFF\n8 12 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n0 0 1\n1 0 1\n1 1 1\n0 1 1\n3 0 2 1\n3 0 3 2\n3 4 5 6\n3 4 6 7\n3 0 1 5\n3 0 5 4\n3 1 2 6\n3 1 6 5\n3 2 3 7\n3 2 7 6\n3 3 0 4\n3 3 4 7\n' > "$T/cube.off"
BASE_KB=0
if /usr/bin/time -f '%M' -o "$T/base.time" "$W" tetra "$T/cube.off" -o "$T/cube.vtu" > /dev/null 2>&1; then
  BASE_KB=$(tail -1 "$T/base.time")
fi
echo "Surfaces (tetrapacs-worker tetra, defaults | tetgen -pq1.414/18): wall s, tets, dihedral min-max;"
echo "B/tet: peak RSS of the tetra run minus the process baseline (${BASE_KB} KB, tetra on a cube) per tet"
echo "surf: the input's smallest interior angle between adjacent faces, a bound on the min dihedral"
echo "of any mesh whose boundary is the surface (or a subdivision of it)"
printf '%-10s %5s | %-4s %7s %7s %8s %13s %6s | %-4s %7s %8s %13s | %6s %6s\n' surface surf tp wall mesh tets \
  dihedral B/tet tg wall tets dihedral wall/tg tets/tg
# the smallest interior angle between adjacent faces of an OFF surface (degrees; the orientation
# taken from the sign of the enclosed volume, as the shared surfaces face inward)
surf_angle() {
  /usr/bin/python3 - "$1" <<'PY' 2>/dev/null || echo -
import sys, numpy as np
w = open(sys.argv[1]).read().split()
nv, nf = int(w[1]), int(w[2])
v = np.array(w[4:4 + 3 * nv], float).reshape(-1, 3)
f = np.array(w[4 + 3 * nv:4 + 3 * nv + 4 * nf], np.int64).reshape(-1, 4)[:, 1:]
n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
if np.einsum("ij,ij->", v[f[:, 0]], n) < 0:
    n = -n
n /= np.linalg.norm(n, axis=1)[:, None]
a = np.concatenate([f[:, 0], f[:, 1], f[:, 2]]); b = np.concatenate([f[:, 1], f[:, 2], f[:, 0]])
opp = np.concatenate([f[:, 2], f[:, 0], f[:, 1]]); fi = np.tile(np.arange(nf), 3)
o = np.argsort(np.minimum(a, b) * nv + np.maximum(a, b), kind="stable")
i, j = fi[o[0::2]], fi[o[1::2]]
th = np.degrees(np.arccos(np.clip(np.einsum("ij,ij->i", n[i], n[j]), -1, 1)))
convex = np.einsum("ij,ij->i", n[i], v[opp[o[1::2]]] - v[a[o[0::2]]]) < 0
print("%.1f" % np.where(convex, 180 - th, 180 + th).min())
PY
}
# one table row: name, surface file (.off or .off.gz)
row() {
  local name=$1 s=$2
  case "$s" in *.gz) zcat "$s" > "$T/$name.off" ;; *) cp "$s" "$T/$name.off" ;; esac
  local sa
  sa=$(surf_angle "$T/$name.off")
  local local_ok=no tw= ttets= tmin= tmax= tmesh= trss= g_ok=no gw= gtets= gmin= gmax=
  if /usr/bin/time -f '%e %M' -o "$T/tp.time" timeout "$TO" "$W" tetra "$s" -o "$T/$name.vtu" \
       > "$T/tp.json" 2> "$T/tp.err"; then
    local_ok=yes
  fi
  read -r tw trss < <(tail -1 "$T/tp.time")
  if [ $local_ok = yes ]; then
    ttets=$(sed -n 's/.*"tets":\([0-9]*\).*/\1/p' "$T/tp.json")
    tmin=$(sed -n 's/.*"min_dihedral":\([0-9.]*\).*/\1/p' "$T/tp.json")
    tmax=$(sed -n 's/.*"max_dihedral":\([0-9.]*\).*/\1/p' "$T/tp.json")
    tmesh=$(sed -n 's/.*"t_mesh":\([0-9.]*\).*/\1/p' "$T/tp.json")
    # the JSON carries full precision; the table three decimals
    read -r tmin tmax tmesh < <(awk -v a="$tmin" -v b="$tmax" -v c="$tmesh" 'BEGIN { printf "%.3f %.3f %.3f\n", a, b, c }')
  fi
  /usr/bin/time -f '%e' -o "$T/time.txt" timeout "$TO" tetgen -pq1.414/18 -NEFV "$T/$name.off" \
    > "$T/tg.txt" 2>&1
  gw=$(tail -1 "$T/time.txt")
  gtets=$(sed -n 's/^ *Mesh tetrahedra: *\([0-9]*\).*/\1/p' "$T/tg.txt")
  if [ -n "$gtets" ]; then
    g_ok=yes
    gmin=$(sed -n 's/^ *Smallest dihedral: *\([0-9.]*\).*/\1/p' "$T/tg.txt")
    gmax=$(sed -n 's/.*Largest dihedral: *\([0-9.]*\).*/\1/p' "$T/tg.txt")
  fi
  printf '%-10s %5s | %-4s %7s %7s %8s %13s %6s | %-4s %7s %8s %13s | %6s %6s\n' "$name" "$sa" "$local_ok" "$tw" \
    "${tmesh:--}" "${ttets:--}" "${tmin:--}-${tmax:--}" \
    "$(awk -v r="$trss" -v b="$BASE_KB" -v t="${ttets:-0}" 'BEGIN{ if (t > 0) printf "%.0f", (r - b) * 1024 / t; else print "-" }')" \
    "$g_ok" "$gw" "${gtets:--}" "${gmin:--}-${gmax:--}" \
    "$(awk -v a="$tw" -v b="$gw" -v ok="$g_ok" 'BEGIN{ if (ok == "yes" && b > 0) printf "%.2f", a / b; else print "-" }')" \
    "$(awk -v a="${ttets:-0}" -v b="${gtets:-0}" 'BEGIN{ if (a > 0 && b > 0) printf "%.2f", a / b; else print "-" }')"
  [ $local_ok = yes ] || sed 's/^/    tetrapacs: /' "$T/tp.err" | tail -2
  [ $g_ok = yes ] || grep -iE 'error|abort|fail|jump|self' "$T/tg.txt" | head -2 | cut -c1-110 | sed 's/^/    tetgen: /'
  rm -f "$T/$name.off" "$T/$name.vtu"
}
for s in "$TP_SHARED"/surfaces/*.off.gz; do
  [ "${BENCH_PART:-}" = masks ] && break
  name=$(basename "$s" .off.gz)
  case "$name" in *_s2) ;; *) [ -n "${BENCH_QUICK:-}" ] && continue ;; esac
  row "$name" "$s"
done
# surfaces the project makes from the shared masks (the mesh command's marching tetrahedra and
# remeshing, written with --surface-out), then meshed by both from that same OFF
for spec in "liver:ct-abdomen/reference/totalsegmentator.nii.gz:5" \
            "spleen:ct-abdomen/reference/totalsegmentator.nii.gz:1"; do
  [ "${BENCH_PART:-}" = masks ] && break
  IFS=: read -r name mask label <<< "$spec"
  [ -f "$TP_SHARED/$mask" ] || continue
  if timeout "$TO" "$W" mesh "$TP_SHARED/$mask" --label "$label" -o "$T/m.vtu" \
       --surface-out "$T/$name-surf.off" > /dev/null 2> "$T/m.err" || [ -s "$T/$name-surf.off" ]; then
    row "$name" "$T/$name-surf.off"
  else
    printf '%-10s | surface not made: %s\n' "$name" "$(tail -1 "$T/m.err" | cut -c1-90)"
  fi
  rm -f "$T/m.vtu" "$T/$name-surf.off"
done

echo
echo "Masks end to end: tetrapacs-worker mesh MASK (cleaning, marching tetrahedra, remeshing, checks,"
echo "tetrahedra, quality, VTU; wall s) | tetgen -pq1.414/18 on the marching-tetrahedra surface of the"
echo "same cleaned mask (mesh --edge-mm 0 --surface-out, constrained Delaunay only, not timed)"
printf '%-8s %-9s | %7s %8s %13s %-8s | %-4s %7s %8s %13s | %7s\n' mask profile wall tets dihedral degraded \
  tg wall tets dihedral wall/tg
# name:mask:label:profile
DEFAULT_MASKS="liver:ct-abdomen/reference/totalsegmentator.nii.gz:5:ct-organ spleen:ct-abdomen/reference/totalsegmentator.nii.gz:1:ct-organ"
# the ct-bone mask of the shared CT, made here (volume, segment): its remeshed surface has edges
# folded at 33-35 degrees, which only the quality stage's subface split takes to 18 degrees
if [ -z "${BENCH_MASKS_ONLY:-}" ] && [ -d "$TP_SHARED/ct-abdomen/dicom" ] && "$W" volume "$TP_SHARED/ct-abdomen/dicom" -o "$T/ct.nii.gz" -q > /dev/null &&
   "$W" segment "$T/ct.nii.gz" --profile ct-bone -o "$T/bone.nii.gz" -q > /dev/null; then
  DEFAULT_MASKS="$DEFAULT_MASKS bone:$T/bone.nii.gz:0:ct-bone"
fi
[ -n "${BENCH_MASKS_ONLY:-}" ] && DEFAULT_MASKS=
for spec in $DEFAULT_MASKS ${BENCH_MASKS:-}; do
  IFS=: read -r name mask label prof <<< "$spec"
  case "$mask" in /*) ;; *) mask=$TP_SHARED/$mask ;; esac
  [ -f "$mask" ] || continue
  mw= mt= mmin= mmax= mdeg= gw= gt= gmin= gmax= grc=
  if /usr/bin/time -f '%e' -o "$T/mesh.time" timeout "$TO" "$W" mesh "$mask" --label "$label" --profile "$prof" \
       -o "$T/m.vtu" --allow-degraded -q > "$T/m.json" 2> "$T/m.err"; then
    mw=$(tail -1 "$T/mesh.time")
    read -r mt mmin mmax mdeg < <(/usr/bin/python3 -c 'import json, sys; j = json.load(open(sys.argv[1]))
print(j["tets"], "%.2f" % j["min_dihedral"], "%.2f" % j["max_dihedral"], "yes" if j["degraded"] else "no")' "$T/m.json")
  else
    sed 's/^/    tetrapacs: /' "$T/m.err" | tail -2
  fi
  if timeout "$TO" "$W" mesh "$mask" --label "$label" --profile "$prof" -o "$T/mc.vtu" --edge-mm 0 --radius-edge 0 \
       --min-dihedral 0 --allow-degraded -q --surface-out "$T/$name-mc.off" > /dev/null 2> "$T/mc.err"; then
    # BENCH_TG_CAP=F: TetGen stops at F times the mesh's wall; a TetGen cut there is slower than
    # the mesh by at least 1/F, printed as a bound ("cut", ">cap", "<ratio")
    cap=$TO
    [ -n "${BENCH_TG_CAP:-}" ] && [ -n "$mw" ] && cap=$(awk -v w="$mw" -v f="$BENCH_TG_CAP" 'BEGIN{ printf "%d", w * f + 1 }')
    /usr/bin/time -f '%e' -o "$T/time.txt" timeout "$cap" tetgen -pq1.414/18 -NEFV "$T/$name-mc.off" > "$T/tg.txt" 2>&1
    grc=$?
    gw=$(tail -1 "$T/time.txt")
    gt=$(sed -n 's/^ *Mesh tetrahedra: *\([0-9]*\).*/\1/p' "$T/tg.txt")
    gmin=$(sed -n 's/^ *Smallest dihedral: *\([0-9.]*\).*/\1/p' "$T/tg.txt")
    gmax=$(sed -n 's/.*Largest dihedral: *\([0-9.]*\).*/\1/p' "$T/tg.txt")
  else
    sed 's/^/    surface: /' "$T/mc.err" | tail -2
  fi
  tgok=$([ -n "$gt" ] && echo yes || echo no) tgw=${gw:--}
  ratio=$(awk -v a="${mw:-0}" -v b="${gw:-0}" -v ok="$gt" 'BEGIN{ if (ok != "" && a > 0 && b > 0) printf "%.2fx", a / b; else print "-" }')
  if [ "${grc:-0}" = 124 ] && [ -z "$gt" ]; then
    tgok=cut tgw=">$cap"
    ratio=$(awk -v a="${mw:-0}" -v b="$cap" 'BEGIN{ if (a > 0) printf "<%.2fx", a / b; else print "-" }')
  fi
  printf '%-8s %-9s | %7s %8s %13s %-8s | %-4s %7s %8s %13s | %7s\n' "$name" "$prof" "${mw:--}" "${mt:--}" \
    "${mmin:--}-${mmax:--}" "${mdeg:--}" "$tgok" "$tgw" "${gt:--}" "${gmin:--}-${gmax:--}" "$ratio"
  rm -f "$T/m.vtu" "$T/mc.vtu" "$T/$name-mc.off"
done
echo
echo "Bars: 100% success; dihedral >= 15 and <= 160; wall <= 1.0x TetGen where it succeeds;"
echo "tets <= 1.2x TetGen; kernel >= 2x TetGen on both point sets; <= 100 bytes per tet;"
echo "masks: dihedral in [18, 160] or said degraded, mesh end to end <= 1.0x TetGen on the MC surface."
