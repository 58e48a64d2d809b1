/* cmd_tetra: `tetrapacs-worker tetra SURFACE.off[.gz] -o OUT.vtu [options]`: meshes the region a
 * closed surface encloses (cdt.h) and writes the mesh as VTU; the offline entry for the TetGen
 * comparison. Prints one JSON line with the result's figures on stdout. With no options the
 * result meets the quality bars (cdt_opts_default). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <malloc.h>

#include "clock.h"
#include "cdt.h"
#include "cmd.h"
#include "surf.h"
#include "tetmesh.h"
#include "tp_err.h"
#include "vtu.h"

static void usage(FILE *f)
{
  fprintf(f, "usage: tetrapacs-worker tetra SURFACE.off[.gz] -o OUT.vtu [--radius-edge Q]\n"
             "         [--min-dihedral D] [--max-dihedral D] [--max-steiner N] [--no-quality]\n"
             "         [--no-check]\n"
             "  --radius-edge Q   refine tets with circumradius/shortest edge > Q (default 2; 0 off)\n"
             "  --min-dihedral D  sliver elimination target in degrees (default 18)\n"
             "  --max-dihedral D  largest dihedral angle target (default 155)\n"
             "  --max-steiner N   cap on added points (default 20 x surface vertices)\n"
             "  --sliver-refine N circumcentre insertions per pass for tets bad only by their\n"
             "                    dihedral angles (default 0: left to sliver elimination)\n"
             "  --no-quality      boundary recovery and colouring only (constrained Delaunay)\n"
             "  --no-check        skip the input surface check (manifold, orientation, self-\n"
             "                    intersection) before meshing; the check also turns components\n"
             "                    that face inward (a writer's opposite winding) outward\n");
}

int cmd_tetra(int argc, char **argv)
{
  const char *in = NULL, *outp = NULL;
  struct cdt_opts o;
  int check = 1;
  cdt_opts_default(&o);
  /* memory: every block from 128 KiB up is its own mapping (no dynamic threshold), so that a
   * freed array goes back to the system at once and a growing one is moved by mremap, its
   * untouched capacity never resident; the mesher's peak is then what it really holds */
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);
  mallopt(M_TRIM_THRESHOLD, 256 * 1024);
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i];
    double v;
    if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
      usage(stdout);
      return 0;
    } else if (!strcmp(a, "-o") && i + 1 < argc) outp = argv[++i];
    else if (!strcmp(a, "--radius-edge") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 100, &v)) goto badarg;
      o.radius_edge = v;
    } else if (!strcmp(a, "--min-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 30, &v)) goto badarg;
      o.min_dihedral = v;
    } else if (!strcmp(a, "--max-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 120, 180, &v)) goto badarg;
      o.max_dihedral = v;
    } else if (!strcmp(a, "--max-steiner") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 1, 1e9, &v)) goto badarg;
      o.max_steiner = (int)v;
    } else if (!strcmp(a, "--sliver-refine") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 1e9, &v)) goto badarg;
      o.sliver_refine = (int)v;
    } else if (!strcmp(a, "--no-quality")) o.quality = 0;
    else if (!strcmp(a, "--no-check")) check = 0;
    else if (a[0] != '-' && !in) in = a;
    else {
      fprintf(stderr, "tetrapacs-worker tetra: unexpected argument '%s'\n", a);
      usage(stderr);
      return tp_err_exit(TP_EINVAL);
    }
    continue;
  badarg:
    fprintf(stderr, "tetrapacs-worker tetra: bad value '%s' for %s\n", argv[i], a);
    return tp_err_exit(TP_EINVAL);
  }
  if (!in || !outp) {
    usage(stderr);
    return tp_err_exit(TP_EINVAL);
  }
  char err[512];
  struct surface s = {0};
  struct tetmesh m = {0};
  struct cdt_stats st;
  double *mind = NULL;
  double t0 = clock_now();
  int rc = surf_read_off(in, &s, err, sizeof err);
  if (rc) goto fail;
  int flipped = 0;
  if (check && (rc = surf_orient_outward(&s, &flipped, err, sizeof err))) goto fail;
  malloc_trim(0); /* the surface check's freed working memory back to the system */
  double t1 = clock_now();
  if ((rc = cdt_mesh_surface(&s, &o, &m, &st, err, sizeof err))) goto fail;
  double t2 = clock_now();
  mind = malloc((size_t)(m.nt ? m.nt : 1) * sizeof *mind);
  if (!mind) {
    rc = TP_ENOMEM;
    snprintf(err, sizeof err, "out of memory");
    goto fail;
  }
  tetmesh_min_dihedrals(&m, mind);
  if ((rc = vtu_write(outp, &m, mind, err, sizeof err))) goto fail;
  printf("{\"surface\":\"%s\",\"flipped_components\":%d,\"vertices\":%d,\"tets\":%d,\"steiner\":%d,\"steiner_surface\":%d,"
         "\"refined\":%d,\"slivers_flipped\":%d,\"slivers_pulled\":%d,\"slivers_inserted\":%d,"
         "\"min_dihedral\":%.3f,\"max_dihedral\":%.3f,\"t_read_check\":%.3f,\"t_delaunay\":%.3f,"
         "\"t_recover\":%.3f,\"t_quality\":%.3f,\"t_mesh\":%.3f,\"hist_before\":[",
         in, flipped, m.nv, m.nt, st.steiner, st.steiner_surface, st.refined, st.slivers_flipped,
         st.slivers_pulled, st.slivers_inserted, st.min_dihedral, st.max_dihedral, t1 - t0, st.t_delaunay,
         st.t_recover, st.t_quality, t2 - t1);
  for (int i = 0; i < CDT_HIST_BINS; i++) printf("%s%ld", i ? "," : "", st.hist_before[i]);
  printf("],\"hist_after\":[");
  for (int i = 0; i < CDT_HIST_BINS; i++) printf("%s%ld", i ? "," : "", st.hist_after[i]);
  printf("],\"quality_fallback\":%s}\n", st.quality_fallback ? "true" : "false");
  if (st.quality_fallback)
    fprintf(stderr, "tetrapacs-worker tetra: quality stage failed (%s); mesh without it\n",
            st.quality_error);
  free(mind);
  tetmesh_free(&m);
  surface_free(&s);
  return 0;
fail:
  fprintf(stderr, "tetrapacs-worker tetra: %s: %s\n", tp_strerror(rc), err);
  free(mind);
  tetmesh_free(&m);
  surface_free(&s);
  return tp_err_exit(rc);
}
