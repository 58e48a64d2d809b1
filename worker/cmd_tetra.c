/* cmd_tetra: `tetrapacs-worker tetra SURFACE.off[.gz] -o OUT.vtu [options]`: meshes the region a
 * closed surface encloses (cdt.h) and writes the mesh as VTU; the offline entry for the TetGen
 * comparison, over pipe_tetra (pipe.h, the tail `mesh` shares). Prints one JSON line with the
 * result's figures on stdout, "degraded" among them (the quality stage fell back). With no
 * options the result meets the quality bars (cdt_opts_default). */
#include <cjson/cJSON.h>
#include <malloc.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "clock.h"
#include "cmd.h"
#include "off.h"
#include "pipe.h"
#include "surf.h"
#include "tp_err.h"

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
  const char *in = NULL;
  struct pipe_tetra_opts o;
  pipe_tetra_opts_default(&o); /* orient (the surface check) on, no mesh check: meshinfo's job */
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
    } else if (!strcmp(a, "-o") && i + 1 < argc) o.out_path = argv[++i];
    else if (!strcmp(a, "--radius-edge") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 100, &v)) goto badarg;
      o.cdt.radius_edge = v;
    } else if (!strcmp(a, "--min-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 30, &v)) goto badarg;
      o.cdt.min_dihedral = v;
    } else if (!strcmp(a, "--max-dihedral") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 120, 180, &v)) goto badarg;
      o.cdt.max_dihedral = v;
    } else if (!strcmp(a, "--max-steiner") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 1, 1e9, &v)) goto badarg;
      o.cdt.max_steiner = (int)v;
    } else if (!strcmp(a, "--sliver-refine") && i + 1 < argc) {
      if (cmd_parse_num(argv[++i], 0, 1e9, &v)) goto badarg;
      o.cdt.sliver_refine = (int)v;
    } else if (!strcmp(a, "--no-quality")) o.cdt.quality = 0;
    else if (!strcmp(a, "--no-check")) o.orient = 0;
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
  if (!in || !o.out_path) {
    usage(stderr);
    return tp_err_exit(TP_EINVAL);
  }
  char err[512];
  struct surface s = {0};
  struct pipe_tetra_report r;
  double t0 = clock_now();
  int rc = off_read(in, &s, err, sizeof err);
  double t_read = clock_now() - t0;
  if (!rc) rc = pipe_tetra(&s, &o, NULL, &r, err, sizeof err);
  surface_free(&s);
  if (rc) {
    fprintf(stderr, "tetrapacs-worker tetra: %s: %s\n", tp_strerror(rc), err);
    return tp_err_exit(rc);
  }
  cJSON *j = cJSON_CreateObject();
  if (j) {
    cJSON_AddStringToObject(j, "surface", in);
    pipe_tetra_json(j, &r);
    cJSON_ReplaceItemInObject(j, "t_read_check", cJSON_CreateNumber(t_read + r.t_orient));
  }
  if ((rc = cmd_print_json("tetra", j))) return tp_err_exit(rc);
  if (r.degraded) fprintf(stderr, "tetrapacs-worker tetra: degraded: %s\n", r.reason);
  return 0;
}
