/* cmd_mesh: `tetrapacs-worker mesh MASK.nii[.gz] -o OUT.vtu [options]` (label mask -> surface ->
 * remeshed surface -> constrained Delaunay tetrahedral mesh -> VTU) and `tetrapacs-worker meshinfo
 * OUT.vtu` (counts, volume, quality histograms and the validity checks of a mesh file, as JSON,
 * or as text with --text).
 *
 * mesh: nii_read_mask, then pipe_mesh (pipe.h: mc_extract -> surf_check -> remesh to --edge-mm
 * within 0.45 voxel of it -> surf_check -> cdt_mesh_surface -> tetmesh_check (positive,
 * conforming, closed boundary, volume equal to the surface's to 1e-9) -> vtu_write). A mesh that
 * fails a check is not written; one whose quality stage fell back, or whose dihedral angles leave
 * the quality bar (pipe.h: [18, 160] degrees), is written and reported as "degraded" (with
 * "degraded_reason", a line on stderr, and exit status TP_EDEGRADED unless --allow-degraded).
 * One JSON line of figures goes to stdout. Coordinates are LPS mm. meshinfo says degraded too
 * (a line, and "degraded" in its JSON), but a degraded mesh is still a valid one. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "clock.h"
#include "cdt.h"
#include "clean.h"
#include "cli.h"
#include "cmd.h"
#include "nii.h"
#include "off.h"
#include "surfio.h"
#include "pipe.h"
#include "sloc.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"
#include "vtu.h"

enum {
  M_OUT = 256, M_LABEL, M_EDGE, M_RADIUS_EDGE, M_MIN_DIH, M_MAX_STEINER, M_SURFACE_OUT, M_ALLOW_DEGRADED, M_PROFILE,
  M_NO_CLEAN, M_MIN_COMP, M_CLOSE, M_OPEN, M_MAX_PIECE, M_NO_FILL
};

static const struct cli_opt mesh_opts_table[] = {
  {M_OUT, "output", 'o', "OUT.vtu", "the tetrahedral mesh (VTK XML unstructured grid)", 1},
  {M_LABEL, "label", 0, "N", "mesh the voxels equal to N (default 0: every non-zero voxel)", 0},
  {M_EDGE, "edge-mm", 0, "H", "remesh the surface to edge length H mm (default 2 x the smallest\n"
                             "voxel spacing; 0 keeps the marching-tetrahedra surface)", 0},
  {M_RADIUS_EDGE, "radius-edge", 0, "Q", "refine tetrahedra above this circumradius/shortest edge (default 2)", 0},
  {M_MIN_DIH, "min-dihedral", 0, "D", "sliver elimination target, degrees (default 18)", 0},
  {M_MAX_STEINER, "max-steiner", 0, "N", "cap on added points (default 20 x surface vertices); a quality\n"
                                        "stage that reaches it leaves the mesh without it (\"degraded\")", 0},
  {M_SURFACE_OUT, "surface-out", 0, "S.stl|.vtp|.off[.gz]", "also write the surface that was meshed, in the format of its\n"
                                                          "ending: binary STL, VTK XML PolyData or OFF (.gz compresses)", 0},
  {M_PROFILE, "profile", 0, "P", "profile P's mask cleaning thresholds (mr-brain, ct-bone, ct-organ,\n"
                                 "generic; default: the one named in the mask's header, as segment\n"
                                 "writes it, else generic); with ct-organ the first surface is also\n"
                                 "reshaped (docs/worker.md)", 0},
  {M_NO_CLEAN, "no-clean", 0, NULL, "mesh the mask as it is (no cleaning; one region, the label or 1)", 0},
  {M_MIN_COMP, "min-component-mm3", 0, "V", "cleaning: remove components smaller than V mm^3", 0},
  {M_CLOSE, "close-mm", 0, "R", "cleaning: closing radius (its pieces that close handles are added; 0 off)", 0},
  {M_OPEN, "open-mm", 0, "R", "cleaning: opening radius (its pieces that cut handles are cut; 0 off)", 0},
  {M_MAX_PIECE, "max-piece-mm3", 0, "V", "cleaning: the largest piece the closing may add or the opening cut", 0},
  {M_NO_FILL, "no-fill", 0, NULL, "cleaning: keep cavities (background enclosed by the mask)", 0},
  {M_ALLOW_DEGRADED, "allow-degraded", 0, NULL, "exit 0 for a degraded mesh (dihedral angles outside [18, 160]\n"
                                               "degrees, or a quality stage that fell back); without it 106", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd mesh_cmd = {
  "mesh", "MASK.nii[.gz]", "  MASK                      a label mask (NIfTI, integer values 0..255)\n", mesh_opts_table,
  "Points are patient LPS millimetres. Prints one JSON object of figures on stdout.\n", 0,
};

static const char *const mesh_stages[] = {"surface", "remesh", "tetrahedra", "check", "write"};

int cmd_mesh(int argc, char **argv)
{
  double v;
  struct pipe_mesh_opts o;
  struct cli c;
  int id, allow_degraded = 0, no_clean = 0;
  /* the profile's thresholds first, the single ones over them whatever the order given */
  double min_comp = -1, close_mm = -1, open_mm = -1, max_piece = -1;
  int no_fill = 0;
  enum seg_profile prof = SEG_GENERIC;
  const char *prof_from = "default";
  pipe_mesh_opts_default(&o);
  cli_init(&c, &mesh_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0) {
    switch (id) {
    case M_OUT: o.out_path = c.val; break;
    case M_LABEL:
      if (cli_int(c.val, 0, 255, &o.label)) return cli_bad_value(&c, "a label 0..255");
      break;
    case M_EDGE:
      if (cli_num(c.val, 0, 1000, &v)) return cli_bad_value(&c, "0..1000 mm");
      o.edge_mm = v;
      break;
    case M_RADIUS_EDGE:
      if (cli_num(c.val, 0, 100, &v)) return cli_bad_value(&c, "0..100");
      o.cdt.radius_edge = v;
      break;
    case M_MIN_DIH:
      if (cli_num(c.val, 0, 30, &v)) return cli_bad_value(&c, "0..30 degrees");
      o.cdt.min_dihedral = v;
      break;
    case M_MAX_STEINER:
      if (cli_int(c.val, 1, 1000000000L, &o.cdt.max_steiner)) return cli_bad_value(&c, "an integer >= 1");
      break;
    case M_SURFACE_OUT:
      if (surfio_format(c.val) == SURFIO_UNKNOWN) return cli_bad_value(&c, "a name ending in " SURFIO_ENDINGS);
      o.surface_out = c.val;
      break;
    case M_ALLOW_DEGRADED: allow_degraded = 1; break;
    case M_PROFILE:
      if (seg_parse_profile(c.val, &prof)) return cli_bad_value(&c, "mr-brain, ct-bone, ct-organ or generic");
      prof_from = "option";
      break;
    case M_NO_CLEAN: no_clean = 1; break;
    case M_MIN_COMP:
      if (cli_num(c.val, 0, 1e9, &min_comp)) return cli_bad_value(&c, "0..1e9 mm^3");
      break;
    case M_CLOSE:
      if (cli_num(c.val, 0, 50, &close_mm)) return cli_bad_value(&c, "0..50 mm");
      break;
    case M_OPEN:
      if (cli_num(c.val, 0, 50, &open_mm)) return cli_bad_value(&c, "0..50 mm");
      break;
    case M_MAX_PIECE:
      if (cli_num(c.val, 0, 1e9, &max_piece)) return cli_bad_value(&c, "0..1e9 mm^3");
      break;
    case M_NO_FILL: no_fill = 1; break;
    default: break;
    }
  }
  if (id == CLI_EXIT) return c.status;
  if (c.nops != 1) return cli_usage_error(&c, "one MASK expected (%d given)", c.nops);
  if (!o.out_path) return cli_usage_error(&c, "-o OUT.vtu is required");
  const char *in = c.ops[0];
  char err[512] = "";
  /* a mask segment wrote names its profile in the header: clean it as that profile's anatomy */
  char descrip[80];
  int rc = nii_read_descrip(in, descrip, err, sizeof err);
  if (rc) {
    fprintf(stderr, "tetrapacs-worker mesh: %s: %s\n", tp_strerror(rc), err);
    return tp_err_exit(rc);
  }
  if (!strcmp(prof_from, "default") && !pipe_mask_profile(descrip, &prof)) prof_from = "mask header";
  pipe_mesh_opts_profile(prof, &o);
  if (min_comp >= 0) o.clean.min_component_mm3 = min_comp;
  if (close_mm >= 0) o.clean.close_mm = close_mm;
  if (open_mm >= 0) o.clean.open_mm = open_mm;
  if (max_piece >= 0) o.clean.max_piece_mm3 = max_piece;
  if (no_fill) o.clean.fill_cavities = 0;
  if (no_clean) o.clean.enabled = 0;
  struct cli_progress pr;
  cli_progress_init(&pr, &c, mesh_stages, 5);
  o.progress = (struct pipe_progress){cli_progress_fn, &pr};

  struct mask m = {0};
  struct pipe_mesh_report r;
  double t0 = clock_now();
  rc = nii_read_mask(in, &m, err, sizeof err);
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
    cJSON_AddStringToObject(j, "profile", seg_profile_name(prof));
    cJSON_AddStringToObject(j, "profile_from", prof_from);
    pipe_mesh_json(j, &r);
    cJSON_AddNumberToObject(j, "t_read", t_read);
  }
  if ((rc = cmd_print_json("mesh", j))) return tp_err_exit(rc);
  if (r.tetra.degraded) {
    char msg[480];
    snprintf(msg, sizeof msg, "degraded: %s", r.tetra.reason);
    cli_progress_warn(&pr, "tetrahedra", msg);
    if (!allow_degraded) {
      /* the mesh is written (a complete, valid mesh), but a script must not take it for one
       * that meets the bar */
      fprintf(stderr, "tetrapacs-worker mesh: %s: %s written but degraded (--allow-degraded accepts it)\n",
              tp_strerror(TP_EDEGRADED), o.out_path);
      return tp_err_exit(TP_EDEGRADED);
    }
  }
  return 0;
}

/* ---- meshinfo ---- */

enum { I_SURFACE = 256, I_TEXT };

static const struct cli_opt info_opts_table[] = {
  {I_SURFACE, "surface", 0, "S.off[.gz]", "also check that the mesh fills exactly that surface (volume to\n"
                                          "1e-9, boundary on it)", 0},
  {I_TEXT, "text", 0, NULL, "the human form (counts, histograms, one line per check) instead of JSON", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd info_cmd = {
  "meshinfo", "MESH.vtu", "  MESH                      a tetrahedral mesh (VTU, as mesh and tetra write it)\n",
  info_opts_table,
  "Prints one JSON object (counts, regions, volume, quality histograms, each check and \"valid\").\n"
  "Exit status 0 only when every check passes.\n", 0,
};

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

/* meshinfo --surface: the mesh against the input surface S */
struct surf_cmp {
  int read_ok;       /* S read and turned outward (else err says why) */
  char err[512];
  double volume;     /* the volume S encloses */
  int volume_ok;     /* the mesh's volume equal to it to 1e-9 */
  double hausdorff;  /* boundary to S, both ways (HUGE_VAL: not measured) */
  int boundary_ok;   /* boundary on S and covering it */
};

/* The input surface S read and turned outward, the mesh's volume equal to the one S encloses,
 * and the mesh's boundary b (brc 0 when extracted and valid) on S and covering it. in_s: S,
 * freed by the caller. */
static void input_surface(const char *surfp, const struct tetmesh_report *r, int brc, const struct surface *b,
                          struct surface *in_s, struct surf_cmp *sc)
{
  int flipped = 0;
  memset(sc, 0, sizeof *sc);
  sc->hausdorff = HUGE_VAL;
  int src = off_read(surfp, in_s, sc->err, sizeof sc->err);
  if (!src) src = surf_orient_outward(in_s, &flipped, sc->err, sizeof sc->err);
  if (src) return;
  sc->read_ok = 1;
  sc->volume = surf_volume(in_s);
  sc->volume_ok = fabs(r->volume - sc->volume) <= 1e-9 * fabs(sc->volume);
  /* boundary on the surface and covering it: both one-sided distances ~ 0 (only measured
   * when the volumes agree: between unrelated surfaces the search would scan the grid) */
  sc->boundary_ok = sc->volume_ok && !brc && sloc_hausdorff(b, in_s, &sc->hausdorff) == 0 && sc->hausdorff <= 1e-6;
}

static void print_surface(const char *surfp, const struct surf_cmp *sc)
{
  if (!sc->read_ok) {
    printf("  %s input surface %s: %s\n", mark(0), surfp, sc->err);
    return;
  }
  printf("  %s volume equals the volume %s encloses (%.6f mm3) to 1e-9 relative\n", mark(sc->volume_ok), surfp,
         sc->volume);
  if (sc->volume_ok)
    printf("  %s boundary is the input surface or a subdivision of it (Hausdorff %.2e mm)\n", mark(sc->boundary_ok),
           sc->hausdorff);
  else printf("  %s boundary is the input surface or a subdivision of it (volumes differ)\n", mark(0));
}

/* one check of the JSON form: {"name":..., "ok":..., "detail":...} */
static void add_check(cJSON *arr, const char *name, int ok, const char *fmt, ...)
  __attribute__((format(printf, 4, 5)));
static void add_check(cJSON *arr, const char *name, int ok, const char *fmt, ...)
{
  char d[600];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(d, sizeof d, fmt, ap);
  va_end(ap);
  cJSON *o = cJSON_CreateObject();
  if (!o) return;
  cJSON_AddStringToObject(o, "name", name);
  cJSON_AddBoolToObject(o, "ok", ok);
  cJSON_AddStringToObject(o, "detail", d);
  cJSON_AddItemToArray(arr, o);
}

int cmd_meshinfo(int argc, char **argv)
{
  const char *surfp = NULL;
  int text = 0, id;
  struct cli c;
  cli_init(&c, &info_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0) {
    if (id == I_SURFACE) surfp = c.val;
    else if (id == I_TEXT) text = 1;
  }
  if (id == CLI_EXIT) return c.status;
  if (c.nops != 1) return cli_usage_error(&c, "one MESH expected (%d given)", c.nops);
  const char *in = c.ops[0];
  char err[512] = "", berr[512] = "";
  struct tetmesh m = {0};
  struct surface b = {0}, in_s = {0};
  struct tetmesh_report r;
  struct surf_report br;
  struct surf_cmp sc;
  double *stored = NULL, *mind = NULL;
  cJSON *j = NULL;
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
  int vol_ok = fabs(r.volume - r.boundary_volume) <= 1e-9 * fabs(r.volume);
  if (surfp) input_surface(surfp, &r, brc, &b, &in_s, &sc);
  int surf_ok = !surfp || (sc.read_ok && sc.volume_ok && sc.boundary_ok);
  int all = !crc && !brc && vol_ok && dih_ok && surf_ok;
  /* quality is not validity: a valid mesh outside the bar is still valid, but said degraded */
  char dreason[200] = "";
  int floor_low = 0;
  int degraded = m.nt > 0 && !r.bad_index &&
                 pipe_quality_bar(r.min_dihedral, r.max_dihedral, dreason, sizeof dreason, &floor_low);
  long nb = 0;
  for (int v = 0; v < m.nv; v++) nb += m.boundary[v] != 0;
  if (text) {
    print_summary(in, &m, &r);
    printf("checks\n");
    printf("  %s indices in range, four distinct vertices per tetrahedron (%ld bad)\n", mark(!r.bad_index),
           r.bad_index);
    printf("  %s every tetrahedron positively oriented (exact orient3d; %ld not)\n",
           mark(!r.nonpositive && !r.bad_index), r.nonpositive);
    printf("  %s conforming: %ld interior faces in two tetrahedra, %ld boundary faces in one, %ld other\n",
           mark(!r.nonconforming && !r.bad_index), r.interior_faces, r.boundary_faces, r.nonconforming);
    printf("  %s boundary faces form a closed oriented surface (%ld bad edges)\n",
           mark(!r.boundary_bad_edges && !r.bad_index), r.boundary_bad_edges);
    if (!brc)
      printf("  %s boundary surface: %d components, genus %d, manifold, outward, no self-intersection\n", mark(1),
             br.components, br.genus);
    else printf("  %s boundary surface: %s\n", mark(0), berr);
    printf("  %s boundary flags match the boundary faces (%ld differ)\n", mark(!r.boundary_flag_bad),
           r.boundary_flag_bad);
    printf("  %s volume equals the volume the boundary encloses to 1e-9 relative\n", mark(vol_ok));
    if (stored)
      printf("  %s stored min_dihedral matches a recomputation (max difference %.2e)\n", mark(dih_ok), maxdiff);
    if (surfp) print_surface(surfp, &sc);
    if (degraded) printf("quality: DEGRADED: %s\n", dreason);
    else if (m.nt > 0 && !r.bad_index)
      printf("quality: dihedral angles within the quality bar [%g, %g]\n", PIPE_BAR_MIN_DIHEDRAL, PIPE_BAR_MAX_DIHEDRAL);
    printf("result: %s\n", all ? (degraded ? "valid, DEGRADED" : "valid") : "INVALID");
  } else {
    j = cJSON_CreateObject();
    if (!j) {
      rc = TP_ENOMEM;
      goto fail;
    }
    cJSON_AddStringToObject(j, "command", "meshinfo");
    cJSON_AddStringToObject(j, "mesh", in);
    cJSON_AddBoolToObject(j, "valid", all);
    cJSON_AddBoolToObject(j, "degraded", degraded);
    if (degraded) cJSON_AddStringToObject(j, "degraded_reason", dreason);
    cJSON *qb = cJSON_AddObjectToObject(j, "quality_bar");
    cJSON_AddNumberToObject(qb, "min_dihedral", PIPE_BAR_MIN_DIHEDRAL);
    cJSON_AddNumberToObject(qb, "max_dihedral", PIPE_BAR_MAX_DIHEDRAL);
    cJSON_AddNumberToObject(qb, "floor_min_dihedral", PIPE_FLOOR_MIN_DIHEDRAL);
    cJSON_AddBoolToObject(qb, "below_floor", floor_low);
    cJSON_AddStringToObject(j, "frame", "LPS mm");
    cJSON_AddNumberToObject(j, "points", m.nv);
    cJSON_AddNumberToObject(j, "boundary_points", (double)nb);
    cJSON_AddNumberToObject(j, "unused_points", (double)r.unused_vertices);
    cJSON_AddNumberToObject(j, "tetrahedra", m.nt);
    cJSON *regs = cJSON_AddArrayToObject(j, "regions");
    long cnt[256] = {0}, other = 0;
    for (int t = 0; t < m.nt; t++) {
      if (m.region[t] >= 0 && m.region[t] < 256) cnt[m.region[t]]++;
      else other++;
    }
    for (int l = 0; l < 256; l++) {
      if (!cnt[l]) continue;
      cJSON *o = cJSON_CreateObject();
      cJSON_AddNumberToObject(o, "region", l);
      cJSON_AddNumberToObject(o, "tetrahedra", (double)cnt[l]);
      cJSON_AddItemToArray(regs, o);
    }
    cJSON_AddNumberToObject(j, "tetrahedra_other_regions", (double)other);
    pipe_quality_json(j, &r);
    cJSON_AddNumberToObject(j, "boundary_volume_mm3", r.boundary_volume);
    if (!brc) {
      cJSON_AddNumberToObject(j, "boundary_components", br.components);
      cJSON_AddNumberToObject(j, "boundary_genus", br.genus);
    }
    cJSON *ch = cJSON_AddArrayToObject(j, "checks");
    add_check(ch, "indices", !r.bad_index, "%ld bad tetrahedra", r.bad_index);
    add_check(ch, "positive", !r.nonpositive && !r.bad_index, "%ld not positively oriented", r.nonpositive);
    add_check(ch, "conforming", !r.nonconforming && !r.bad_index, "%ld interior, %ld boundary, %ld other faces",
              r.interior_faces, r.boundary_faces, r.nonconforming);
    add_check(ch, "closed_boundary", !r.boundary_bad_edges && !r.bad_index, "%ld bad edges", r.boundary_bad_edges);
    if (!brc)
      add_check(ch, "boundary_surface", 1, "%d components, genus %d, manifold, outward, no self-intersection",
                br.components, br.genus);
    else add_check(ch, "boundary_surface", 0, "%s", berr);
    add_check(ch, "boundary_flags", !r.boundary_flag_bad, "%ld differ", r.boundary_flag_bad);
    add_check(ch, "volume", vol_ok, "%.6f mm3 against %.6f the boundary encloses", r.volume, r.boundary_volume);
    if (stored) add_check(ch, "stored_min_dihedral", dih_ok, "max difference %.2e", maxdiff);
    if (surfp && !sc.read_ok) add_check(ch, "input_surface", 0, "%s: %s", surfp, sc.err);
    else if (surfp) {
      add_check(ch, "input_surface_volume", sc.volume_ok, "%s encloses %.6f mm3", surfp, sc.volume);
      if (sc.volume_ok) add_check(ch, "input_surface_boundary", sc.boundary_ok, "Hausdorff %.2e mm", sc.hausdorff);
      else add_check(ch, "input_surface_boundary", 0, "volumes differ");
    }
    if ((rc = cmd_print_json("meshinfo", j))) {
      j = NULL;
      goto fail;
    }
    j = NULL;
  }
  free(mind);
  free(stored);
  tetmesh_free(&m);
  surface_free(&b);
  surface_free(&in_s);
  return all ? 0 : tp_err_exit(TP_EMESH);
fail:
  cJSON_Delete(j);
  fprintf(stderr, "tetrapacs-worker meshinfo: %s\n", tp_strerror(rc));
  free(mind);
  free(stored);
  tetmesh_free(&m);
  surface_free(&b);
  surface_free(&in_s);
  return tp_err_exit(rc);
}
