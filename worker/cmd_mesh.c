/* cmd_mesh: `tetrapacs-worker mesh MASK.nii[.gz] -o OUT.vtu [options]` (label mask -> surface ->
 * remeshed surface -> constrained Delaunay tetrahedral mesh -> VTU) and `tetrapacs-worker meshinfo
 * OUT.vtu` (counts, volume, quality histograms and the validity checks of a mesh file).
 *
 * mesh: nii_read_mask -> mc_extract (closed manifold by construction) -> surf_check -> remesh to
 * --edge-mm within 0.45 voxel of it -> surf_check -> cdt_mesh_surface -> tetmesh_check (positive,
 * conforming, closed boundary, volume equal to the surface's to 1e-9) -> vtu_write. A mesh that
 * fails a check is not written. One JSON line of figures goes to stdout. Coordinates are LPS mm. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clock.h"
#include "cdt.h"
#include "cmd.h"
#include "mc.h"
#include "nii.h"
#include "remesh.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"
#include "vtu.h"

static void usage_mesh(FILE *f)
{
  fprintf(f,
          "usage: tetrapacs-worker mesh MASK.nii[.gz] -o OUT.vtu [--label N] [--edge-mm H]\n"
          "         [--radius-edge Q] [--min-dihedral D] [--surface-out S.off[.gz]]\n"
          "  --label N          mesh the voxels equal to N (default 0: every non-zero voxel)\n"
          "  --edge-mm H        remesh the surface to edge length H mm (default 2 x the smallest\n"
          "                     voxel spacing; 0 keeps the marching-tetrahedra surface)\n"
          "  --radius-edge Q    refine tetrahedra above this circumradius/shortest edge (default 2)\n"
          "  --min-dihedral D   sliver elimination target, degrees (default 18)\n"
          "  --surface-out S    also write the surface that was meshed (OFF; .gz compresses)\n"
          "Points are patient LPS millimetres. Prints one JSON line of figures.\n");
}

int cmd_mesh(int argc, char **argv)
{
  const char *in = NULL, *outp = NULL, *surf_out = NULL;
  double edge = -1, v;
  int label = 0;
  struct cdt_opts co;
  cdt_opts_default(&co);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage_mesh(stdout);
      return 0;
    } else if (!strcmp(a, "-o") && i + 1 < argc) outp = argv[++i];
    else if (!strcmp(a, "--label") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 255, &v) || v != floor(v)) goto badarg;
      label = (int)v;
    } else if (!strcmp(a, "--edge-mm") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 1000, &v)) goto badarg;
      edge = v;
    } else if (!strcmp(a, "--radius-edge") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 100, &v)) goto badarg;
      co.radius_edge = v;
    } else if (!strcmp(a, "--min-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 30, &v)) goto badarg;
      co.min_dihedral = v;
    } else if (!strcmp(a, "--surface-out") && i + 1 < argc) surf_out = argv[++i];
    else if (a[0] != '-' && !in) in = a;
    else {
      fprintf(stderr, "tetrapacs-worker mesh: unexpected argument '%s'\n", a);
      usage_mesh(stderr);
      return tp_err_exit(TP_EINVAL);
    }
    continue;
  badarg:
    fprintf(stderr, "tetrapacs-worker mesh: bad value '%s' for %s\n", argv[i], a);
    return tp_err_exit(TP_EINVAL);
  }
  if (!in || !outp) {
    usage_mesh(stderr);
    return tp_err_exit(TP_EINVAL);
  }

  char err[512] = "";
  const char *stage = "read";
  struct mask m = {0};
  struct surface mc = {0}, rs = {0};
  const struct surface *s = &mc;
  struct tetmesh tm = {0};
  struct surf_report sr;
  struct remesh_stats rst;
  struct cdt_stats cst;
  struct tetmesh_report tr;
  double *mind = NULL, hd = 0;
  memset(&rst, 0, sizeof rst);
  double t0 = clock_now();
  int rc = nii_read_mask(in, &m, err, sizeof err);
  if (rc) goto fail;
  double sp[3];
  vol_spacing(m.ijk_to_lps, sp);
  double vox = fmin(sp[0], fmin(sp[1], sp[2]));
  if (edge < 0) edge = 2 * vox;
  double t1 = clock_now();
  stage = "surface";
  if ((rc = mc_extract(&m, label, &mc, err, sizeof err))) goto fail;
  if ((rc = surf_check(&mc, &sr, err, sizeof err))) goto fail;
  int nt_mc = mc.nt;
  double t2 = clock_now();
  if (edge > 0) {
    stage = "remesh";
    struct remesh_opts ro;
    remesh_opts_default(&ro);
    ro.edge = edge;
    ro.max_dist = 0.45 * vox;
    if ((rc = remesh_surface(&mc, &ro, &rs, &rst, err, sizeof err))) goto fail;
    if ((rc = surf_check(&rs, &sr, err, sizeof err))) goto fail;
    s = &rs;
  }
  double t3 = clock_now();
  if (surf_out && (rc = surf_write_off(surf_out, s, err, sizeof err))) goto fail;
  stage = "tetrahedra";
  if ((rc = cdt_mesh_surface(s, &co, &tm, &cst, err, sizeof err))) goto fail;
  double t4 = clock_now();
  for (int t = 0; t < tm.nt && tm.region; t++) tm.region[t] = label ? label : 1;
  stage = "check";
  if ((rc = tetmesh_check(&tm, &tr, err, sizeof err))) goto fail;
  double sv = surf_volume(s);
  if (!(fabs(tr.volume - sv) <= 1e-9 * fabs(sv))) {
    rc = TP_EMESH;
    snprintf(err, sizeof err, "mesh volume %.17g differs from the surface's %.17g", tr.volume, sv);
    goto fail;
  }
  stage = "write";
  mind = malloc((size_t)(tm.nt ? tm.nt : 1) * sizeof *mind);
  if (!mind) {
    rc = TP_ENOMEM;
    snprintf(err, sizeof err, "out of memory");
    goto fail;
  }
  tetmesh_min_dihedrals(&tm, mind);
  if ((rc = vtu_write(outp, &tm, mind, err, sizeof err))) goto fail;
  double t5 = clock_now();
  (void)hd;
  printf("{\"mask\":\"%s\",\"label\":%d,\"voxel_mm\":[%.4f,%.4f,%.4f],\"mc_triangles\":%d,"
         "\"surface_triangles\":%d,\"surface_vertices\":%d,\"components\":%d,\"genus\":%d,"
         "\"edge_mm\":%.4f,\"remesh\":{\"splits\":%ld,\"collapses\":%ld,\"flips\":%ld,"
         "\"moves\":%ld,\"refused\":%ld,\"min_angle\":%.2f,\"min_fold_in\":%.2f,\"min_fold\":%.2f},\"vertices\":%d,\"tets\":%d,"
         "\"steiner\":%d,\"volume_mm3\":%.6f,\"surface_volume_mm3\":%.6f,\"min_dihedral\":%.3f,"
         "\"max_dihedral\":%.3f,\"max_radius_edge\":%.3f,\"t_read\":%.3f,\"t_mc\":%.3f,"
         "\"t_remesh\":%.3f,\"t_tetra\":%.3f,\"t_check_write\":%.3f}\n",
         in, label, sp[0], sp[1], sp[2], nt_mc, s->nt, sr.nv, sr.components, sr.genus, edge,
         rst.splits, rst.collapses, rst.flips, rst.moves, rst.refused, rst.min_angle, rst.min_fold_in,
         rst.min_fold, tm.nv,
         tm.nt, cst.steiner, tr.volume, sv, tr.min_dihedral, tr.max_dihedral, tr.max_radius_edge,
         t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4);
  free(mind);
  tetmesh_free(&tm);
  surface_free(&rs);
  surface_free(&mc);
  mask_free(&m);
  return 0;
fail:
  fprintf(stderr, "tetrapacs-worker mesh: %s (%s): %s\n", tp_strerror(rc), stage, err);
  free(mind);
  tetmesh_free(&tm);
  surface_free(&rs);
  surface_free(&mc);
  mask_free(&m);
  return tp_err_exit(rc);
}

/* ---- meshinfo ---- */

static void usage_info(FILE *f)
{
  fprintf(f, "usage: tetrapacs-worker meshinfo MESH.vtu [--surface S.off[.gz]]\n"
             "  prints counts, volume, dihedral and radius-edge histograms and the validity checks;\n"
             "  --surface also checks that the mesh fills exactly that surface (volume to 1e-9,\n"
             "  boundary on it). Exit status 0 only when every check passes.\n");
}

static const char *mark(int ok)
{
  return ok ? "ok  " : "FAIL";
}

int cmd_meshinfo(int argc, char **argv)
{
  const char *in = NULL, *surfp = NULL;
  for (int i = 1; i < argc; i++) {
    if (!strcmp(argv[i], "--help") || !strcmp(argv[i], "-h")) {
      usage_info(stdout);
      return 0;
    } else if (!strcmp(argv[i], "--surface") && i + 1 < argc) surfp = argv[++i];
    else if (argv[i][0] != '-' && !in) in = argv[i];
    else {
      usage_info(stderr);
      return tp_err_exit(TP_EINVAL);
    }
  }
  if (!in) {
    usage_info(stderr);
    return tp_err_exit(TP_EINVAL);
  }
  char err[512] = "", berr[512] = "";
  struct tetmesh m = {0};
  struct surface b = {0}, in_s = {0};
  struct tetmesh_report r;
  struct surf_report br;
  double *stored = NULL, *mind = NULL;
  int rc = vtu_read(in, &m, &stored, err, sizeof err);
  if (rc) {
    fprintf(stderr, "tetrapacs-worker meshinfo: %s: %s\n", tp_strerror(rc), err);
    return tp_err_exit(rc);
  }
  int crc = tetmesh_check(&m, &r, err, sizeof err);
  if (crc == TP_ENOMEM) {
    rc = crc;
    goto fail;
  }
  long nb = 0;
  for (int v = 0; v < m.nv; v++) nb += m.boundary[v] != 0;
  printf("mesh %s (points in patient LPS mm)\n", in);
  printf("  points %d (boundary %ld, unused %ld), tetrahedra %d\n", m.nv, nb, r.unused_vertices,
         m.nt);
  /* regions */
  {
    int seen[256] = {0}, other = 0;
    long cnt[256] = {0};
    for (int t = 0; t < m.nt; t++) {
      if (m.region[t] >= 0 && m.region[t] < 256) {
        seen[m.region[t]] = 1;
        cnt[m.region[t]]++;
      } else other++;
    }
    printf("  regions:");
    for (int l = 0; l < 256; l++)
      if (seen[l]) printf(" %d (%ld tetrahedra)", l, cnt[l]);
    if (other) printf(" and %d tetrahedra with labels outside 0..255", other);
    printf("\n");
  }
  printf("  volume %.6f mm3; the boundary faces enclose %.6f mm3 (relative difference %.2e)\n",
         r.volume, r.boundary_volume,
         r.volume != 0 ? fabs(r.volume - r.boundary_volume) / fabs(r.volume) : 0.0);
  printf("  dihedral angles: min %.3f, max %.3f degrees\n", r.min_dihedral, r.max_dihedral);
  printf("    %-12s %10s\n", "degrees", "angles");
  for (int i = 0; i < TETMESH_DIH_BINS; i++)
    printf("    %3d - %3d    %10ld\n", 10 * i, 10 * (i + 1), r.dihedral_hist[i]);
  printf("  radius-edge ratio: max %.3f (regular tetrahedron 0.612)\n", r.max_radius_edge);
  for (int i = 0; i < TETMESH_RE_BINS; i++) {
    if (i + 1 < TETMESH_RE_BINS)
      printf("    %5.3f - %5.3f %10ld\n", i ? tetmesh_re_edges[i - 1] : 0.0, tetmesh_re_edges[i],
             r.radius_edge_hist[i]);
    else
      printf("    %5.3f -       %10ld\n", tetmesh_re_edges[i - 1], r.radius_edge_hist[i]);
  }
  /* the boundary surface: closed, outward, no self-intersection */
  int brc = TP_EMESH;
  if (r.nonconforming == 0 && r.bad_index == 0) {
    brc = tetmesh_boundary(&m, &b);
    if (!brc) brc = surf_check(&b, &br, berr, sizeof berr);
    else snprintf(berr, sizeof berr, "%s", tp_strerror(brc));
  } else snprintf(berr, sizeof berr, "not extracted: the faces do not conform");
  /* the stored min_dihedral array against a recomputation */
  double maxdiff = 0;
  int dih_ok = 1;
  mind = malloc((size_t)(m.nt ? m.nt : 1) * sizeof *mind);
  if (!mind) {
    rc = TP_ENOMEM;
    goto fail;
  }
  if (stored && !r.bad_index) {
    tetmesh_min_dihedrals(&m, mind);
    for (int t = 0; t < m.nt; t++) maxdiff = fmax(maxdiff, fabs(mind[t] - stored[t]));
    dih_ok = maxdiff <= 1e-9;
  }
  printf("checks\n");
  printf("  %s indices in range, four distinct vertices per tetrahedron (%ld bad)\n",
         mark(!r.bad_index), r.bad_index);
  printf("  %s every tetrahedron positively oriented (exact orient3d; %ld not)\n",
         mark(!r.nonpositive && !r.bad_index), r.nonpositive);
  printf("  %s conforming: %ld interior faces in two tetrahedra, %ld boundary faces in one, %ld "
         "other\n",
         mark(!r.nonconforming && !r.bad_index), r.interior_faces, r.boundary_faces,
         r.nonconforming);
  printf("  %s boundary faces form a closed oriented surface (%ld bad edges)\n",
         mark(!r.boundary_bad_edges && !r.bad_index), r.boundary_bad_edges);
  if (!brc)
    printf("  %s boundary surface: %d components, genus %d, manifold, outward, no "
           "self-intersection\n",
           mark(1), br.components, br.genus);
  else printf("  %s boundary surface: %s\n", mark(0), berr);
  printf("  %s boundary flags match the boundary faces (%ld differ)\n", mark(!r.boundary_flag_bad),
         r.boundary_flag_bad);
  int vol_ok = fabs(r.volume - r.boundary_volume) <= 1e-9 * fabs(r.volume);
  printf("  %s volume equals the volume the boundary encloses to 1e-9 relative\n", mark(vol_ok));
  if (stored)
    printf("  %s stored min_dihedral matches a recomputation (max difference %.2e)\n",
           mark(dih_ok), maxdiff);
  int surf_ok = 1;
  if (surfp) {
    char serr[512];
    int src = surf_read_off(surfp, &in_s, serr, sizeof serr);
    int flipped = 0;
    if (!src) src = surf_orient_outward(&in_s, &flipped, serr, sizeof serr);
    if (src) {
      printf("  %s input surface %s: %s\n", mark(0), surfp, serr);
      surf_ok = 0;
    } else {
      double sv = surf_volume(&in_s), d = HUGE_VAL;
      int vok = fabs(r.volume - sv) <= 1e-9 * fabs(sv);
      printf("  %s volume equals the volume %s encloses (%.6f mm3) to 1e-9 relative\n",
             mark(vok), surfp, sv);
      /* boundary on the surface and covering it: both one-sided distances ~ 0 (only measured
       * when the volumes agree: between unrelated surfaces the search would scan the grid) */
      int dok = vok && !brc && surf_hausdorff(&b, &in_s, &d) == 0 && d <= 1e-6;
      if (vok)
        printf("  %s boundary is the input surface or a subdivision of it (Hausdorff %.2e mm)\n",
               mark(dok), d);
      else printf("  %s boundary is the input surface or a subdivision of it (volumes differ)\n",
                  mark(0));
      surf_ok = vok && dok;
    }
  }
  int all = !crc && !brc && vol_ok && dih_ok && surf_ok;
  printf("result: %s\n", all ? "valid" : "INVALID");
  free(mind);
  free(stored);
  tetmesh_free(&m);
  surface_free(&b);
  surface_free(&in_s);
  return all ? 0 : tp_err_exit(TP_EMESH);
fail:
  fprintf(stderr, "tetrapacs-worker meshinfo: %s\n", tp_strerror(rc));
  free(mind);
  free(stored);
  tetmesh_free(&m);
  surface_free(&b);
  surface_free(&in_s);
  return tp_err_exit(rc);
}
