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
#include "cli.h"
#include "cmd.h"
#include "off.h"
#include "pipe.h"
#include "surf.h"
#include "tp_err.h"

enum { T_OUT = 256, T_RADIUS_EDGE, T_MIN_DIH, T_MAX_DIH, T_MAX_STEINER, T_SLIVER, T_NO_QUALITY, T_NO_CHECK };

static const struct cli_opt tetra_opts_table[] = {
  {T_OUT, "output", 'o', "OUT.vtu", "the tetrahedral mesh (VTK XML unstructured grid)", 1},
  {T_RADIUS_EDGE, "radius-edge", 0, "Q", "refine tets with circumradius/shortest edge > Q (default 2; 0 off)", 0},
  {T_MIN_DIH, "min-dihedral", 0, "D", "sliver elimination target in degrees (default 18)", 0},
  {T_MAX_DIH, "max-dihedral", 0, "D", "largest dihedral angle target (default 155)", 0},
  {T_MAX_STEINER, "max-steiner", 0, "N", "cap on added points (default 20 x surface vertices)", 0},
  {T_SLIVER, "sliver-refine", 0, "N", "circumcentre insertions per pass for tets bad only by their\n"
                                     "dihedral angles (default 0: left to sliver elimination)", 0},
  {T_NO_QUALITY, "no-quality", 0, NULL, "boundary recovery and colouring only (constrained Delaunay)", 0},
  {T_NO_CHECK, "no-check", 0, NULL, "skip the input surface check (manifold, orientation, self-\n"
                                   "intersection) before meshing; the check also turns components\n"
                                   "that face inward (a writer's opposite winding) outward", 0},
  {0, NULL, 0, NULL, NULL, 0},
};

static const struct cli_cmd tetra_cmd = {
  "tetra", "SURFACE.off[.gz]", "  SURFACE                   a closed surface (OFF; .gz compressed)\n", tetra_opts_table,
  "Prints one JSON object of figures on stdout (\"degraded\" among them: the quality stage fell back).\n", 0,
};

static const char *const tetra_stages[] = {"tetrahedra", "write"};

int cmd_tetra(int argc, char **argv)
{
  struct pipe_tetra_opts o;
  pipe_tetra_opts_default(&o); /* orient (the surface check) on, no mesh check: meshinfo's job */
  /* memory: every block from 128 KiB up is its own mapping (no dynamic threshold), so that a
   * freed array goes back to the system at once and a growing one is moved by mremap, its
   * untouched capacity never resident; the mesher's peak is then what it really holds */
  mallopt(M_MMAP_THRESHOLD, 128 * 1024);
  mallopt(M_TRIM_THRESHOLD, 256 * 1024);
  struct cli c;
  int id;
  double v;
  cli_init(&c, &tetra_cmd, argc, argv);
  while ((id = cli_next(&c)) > 0) {
    switch (id) {
    case T_OUT: o.out_path = c.val; break;
    case T_RADIUS_EDGE:
      if (cli_num(c.val, 0, 100, &v)) return cli_bad_value(&c, "0..100");
      o.cdt.radius_edge = v;
      break;
    case T_MIN_DIH:
      if (cli_num(c.val, 0, 30, &v)) return cli_bad_value(&c, "0..30 degrees");
      o.cdt.min_dihedral = v;
      break;
    case T_MAX_DIH:
      if (cli_num(c.val, 120, 180, &v)) return cli_bad_value(&c, "120..180 degrees");
      o.cdt.max_dihedral = v;
      break;
    case T_MAX_STEINER:
      if (cli_int(c.val, 1, 1000000000L, &o.cdt.max_steiner)) return cli_bad_value(&c, "an integer >= 1");
      break;
    case T_SLIVER:
      if (cli_int(c.val, 0, 1000000000L, &o.cdt.sliver_refine)) return cli_bad_value(&c, "an integer >= 0");
      break;
    case T_NO_QUALITY: o.cdt.quality = 0; break;
    case T_NO_CHECK: o.orient = 0; break;
    default: break;
    }
  }
  if (id == CLI_EXIT) return c.status;
  if (c.nops != 1) return cli_usage_error(&c, "one SURFACE expected (%d given)", c.nops);
  const char *in = c.ops[0];
  if (!o.out_path) return cli_usage_error(&c, "-o OUT.vtu is required");
  char err[512];
  struct surface s = {0};
  struct pipe_tetra_report r;
  double t0 = clock_now();
  int rc = off_read(in, &s, err, sizeof err);
  double t_read = clock_now() - t0;
  struct cli_progress pr;
  cli_progress_init(&pr, &c, tetra_stages, 2);
  o.progress = (struct pipe_progress){cli_progress_fn, &pr};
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
  if (r.degraded) {
    char msg[480];
    snprintf(msg, sizeof msg, "degraded: %s", r.reason);
    cli_progress_warn(&pr, "tetrahedra", msg);
  }
  return 0;
}
