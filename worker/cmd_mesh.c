/* cmd_mesh: `tetrapacs-worker mesh MASK.nii[.gz] -o OUT.vtu [options]` (label mask -> surface ->
 * remeshed surface -> constrained Delaunay tetrahedral mesh -> VTU) and `tetrapacs-worker meshinfo
 * OUT.vtu` (counts, volume, quality histograms and the validity checks of a mesh file).
 *
 * mesh: nii_read_mask, then pipe_mesh (pipe.h: mc_extract -> surf_check -> remesh to --edge-mm
 * within 0.45 voxel of it -> surf_check -> cdt_mesh_surface -> tetmesh_check (positive,
 * conforming, closed boundary, volume equal to the surface's to 1e-9) -> vtu_write). A mesh that
 * fails a check is not written; one whose quality stage fell back is written and reported as
 * "degraded" (with "degraded_reason", and a line on stderr). One JSON line of figures goes to
 * stdout. Coordinates are LPS mm. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clock.h"
#include "cdt.h"
#include "cmd.h"
#include "nii.h"
#include "off.h"
#include "pipe.h"
#include "sloc.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"
#include "vtu.h"

static void usage_mesh(FILE *f)
{
  fprintf(f,
          "usage: tetrapacs-worker mesh MASK.nii[.gz] -o OUT.vtu [--label N] [--edge-mm H]\n"
          "         [--radius-edge Q] [--min-dihedral D] [--max-steiner N] [--surface-out S.off[.gz]]\n"
          "  --label N          mesh the voxels equal to N (default 0: every non-zero voxel)\n"
          "  --edge-mm H        remesh the surface to edge length H mm (default 2 x the smallest\n"
          "                     voxel spacing; 0 keeps the marching-tetrahedra surface)\n"
          "  --radius-edge Q    refine tetrahedra above this circumradius/shortest edge (default 2)\n"
          "  --min-dihedral D   sliver elimination target, degrees (default 18)\n"
          "  --max-steiner N    cap on added points (default 20 x surface vertices); a quality\n"
          "                     stage that reaches it leaves the mesh without it (\"degraded\")\n"
          "  --surface-out S    also write the surface that was meshed (OFF; .gz compresses)\n"
          "Points are patient LPS millimetres. Prints one JSON line of figures.\n");
}

int cmd_mesh(int argc, char **argv)
{
  const char *in = NULL;
  double v;
  struct pipe_mesh_opts o;
  pipe_mesh_opts_default(&o);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage_mesh(stdout);
      return 0;
    } else if (!strcmp(a, "-o") && i + 1 < argc) o.out_path = argv[++i];
    else if (!strcmp(a, "--label") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 255, &v) || v != floor(v)) goto badarg;
      o.label = (int)v;
    } else if (!strcmp(a, "--edge-mm") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 1000, &v)) goto badarg;
      o.edge_mm = v;
    } else if (!strcmp(a, "--radius-edge") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 100, &v)) goto badarg;
      o.cdt.radius_edge = v;
    } else if (!strcmp(a, "--min-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 30, &v)) goto badarg;
      o.cdt.min_dihedral = v;
    } else if (!strcmp(a, "--max-steiner") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 1, 1e9, &v) || v != floor(v)) goto badarg;
      o.cdt.max_steiner = (int)v;
    } else if (!strcmp(a, "--surface-out") && i + 1 < argc) o.surface_out = argv[++i];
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
  if (!in || !o.out_path) {
    usage_mesh(stderr);
    return tp_err_exit(TP_EINVAL);
  }

  char err[512] = "";
  struct mask m = {0};
  struct pipe_mesh_report r;
  double t0 = clock_now();
  int rc = nii_read_mask(in, &m, err, sizeof err);
  double t_read = clock_now() - t0;
  if (!rc) rc = pipe_mesh(&m, &o, NULL, &r, err, sizeof err);
  mask_free(&m);
  if (rc) {
    fprintf(stderr, "tetrapacs-worker mesh: %s: %s\n", tp_strerror(rc), err);
    return tp_err_exit(rc);
  }
  cJSON *j = cJSON_CreateObject();
  if (j) {
    cJSON_AddStringToObject(j, "mask", in);
    pipe_mesh_json(j, &r);
    cJSON_AddNumberToObject(j, "t_read", t_read);
  }
  if ((rc = cmd_print_json("mesh", j))) return tp_err_exit(rc);
  if (r.tetra.degraded) fprintf(stderr, "tetrapacs-worker mesh: degraded: %s\n", r.tetra.reason);
  return 0;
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

/* the counts, regions, volumes and quality histograms of mesh m (path in), report r */
static void print_summary(const char *in, const struct tetmesh *m, const struct tetmesh_report *r)
{
  long nb = 0;
  for (int v = 0; v < m->nv; v++) nb += m->boundary[v] != 0;
  printf("mesh %s (points in patient LPS mm)\n", in);
  printf("  points %d (boundary %ld, unused %ld), tetrahedra %d\n", m->nv, nb, r->unused_vertices,
         m->nt);
  /* regions */
  {
    int seen[256] = {0}, other = 0;
    long cnt[256] = {0};
    for (int t = 0; t < m->nt; t++) {
      if (m->region[t] >= 0 && m->region[t] < 256) {
        seen[m->region[t]] = 1;
        cnt[m->region[t]]++;
      } else other++;
    }
    printf("  regions:");
    for (int l = 0; l < 256; l++)
      if (seen[l]) printf(" %d (%ld tetrahedra)", l, cnt[l]);
    if (other) printf(" and %d tetrahedra with labels outside 0..255", other);
    printf("\n");
  }
  printf("  volume %.6f mm3; the boundary faces enclose %.6f mm3 (relative difference %.2e)\n",
         r->volume, r->boundary_volume,
         r->volume != 0 ? fabs(r->volume - r->boundary_volume) / fabs(r->volume) : 0.0);
  printf("  dihedral angles: min %.3f, max %.3f degrees\n", r->min_dihedral, r->max_dihedral);
  printf("    %-12s %10s\n", "degrees", "angles");
  for (int i = 0; i < TETMESH_DIH_BINS; i++)
    printf("    %3d - %3d    %10ld\n", 10 * i, 10 * (i + 1), r->dihedral_hist[i]);
  printf("  radius-edge ratio: max %.3f (regular tetrahedron 0.612)\n", r->max_radius_edge);
  for (int i = 0; i < TETMESH_RE_BINS; i++) {
    if (i + 1 < TETMESH_RE_BINS)
      printf("    %5.3f - %5.3f %10ld\n", i ? tetmesh_re_edges[i - 1] : 0.0, tetmesh_re_edges[i],
             r->radius_edge_hist[i]);
    else
      printf("    %5.3f -       %10ld\n", tetmesh_re_edges[i - 1], r->radius_edge_hist[i]);
  }
}

/* meshinfo --surface: the input surface S read and turned outward, the mesh's volume equal to
 * the one S encloses, and the mesh's boundary b (brc 0 when extracted and valid) on S and
 * covering it; each check printed. 1 when all pass. in_s: S, freed by the caller. */
static int input_surface_ok(const char *surfp, const struct tetmesh_report *r, int brc, const struct surface *b,
                            struct surface *in_s)
{
  char serr[512];
  int src = off_read(surfp, in_s, serr, sizeof serr);
  int flipped = 0;
  if (!src) src = surf_orient_outward(in_s, &flipped, serr, sizeof serr);
  if (src) {
    printf("  %s input surface %s: %s\n", mark(0), surfp, serr);
    return 0;
  }
  double sv = surf_volume(in_s), d = HUGE_VAL;
  int vok = fabs(r->volume - sv) <= 1e-9 * fabs(sv);
  printf("  %s volume equals the volume %s encloses (%.6f mm3) to 1e-9 relative\n",
         mark(vok), surfp, sv);
  /* boundary on the surface and covering it: both one-sided distances ~ 0 (only measured
   * when the volumes agree: between unrelated surfaces the search would scan the grid) */
  int dok = vok && !brc && sloc_hausdorff(b, in_s, &d) == 0 && d <= 1e-6;
  if (vok)
    printf("  %s boundary is the input surface or a subdivision of it (Hausdorff %.2e mm)\n",
           mark(dok), d);
  else printf("  %s boundary is the input surface or a subdivision of it (volumes differ)\n",
              mark(0));
  return vok && dok;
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
  print_summary(in, &m, &r);
  /* the boundary surface: closed, outward, no self-intersection */
  int brc = TP_EMESH;
  if (r.nonconforming == 0 && r.bad_index == 0) {
    brc = tetmesh_boundary(&m, &b);
    if (!brc) brc = surf_check(&b, &br, berr, sizeof berr);
    else tp_fail(berr, sizeof berr, brc, "%s", tp_strerror(brc));
  } else tp_fail(berr, sizeof berr, brc, "not extracted: the faces do not conform");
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
  int surf_ok = !surfp || input_surface_ok(surfp, &r, brc, &b, &in_s);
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
