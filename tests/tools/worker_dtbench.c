/* worker_dtbench: the Delaunay kernel alone (worker/dt3.c) on a TetGen .node file, for
 * tests/bench/mesh.sh, which runs `tetgen` on the same file in the same run.
 *   worker_dtbench gen random N OUT.node   N uniform random points in the unit cube
 *   worker_dtbench gen grid M OUT.node     an M^3 regular grid (every cell's corners cospherical)
 *   worker_dtbench run IN.node             triangulate; prints one line: points, tets, seconds
 *                                          (triangulation only, not reading: wall and CPU, as
 *                                          TetGen's "Delaunay seconds" is CPU), the process's peak
 *                                          RSS bytes ("rss", the input points included) and the
 *                                          kernel's own ("kernel_bytes": the peak during the
 *                                          triangulation minus the resident set before it; the
 *                                          peak is reset through /proc/self/clear_refs first) */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#include "dt3.h"
#include "pred.h"

/* "VmRSS" or "VmHWM" of /proc/self/status in bytes, -1 if unavailable */
static long status_bytes(const char *key)
{
  FILE *f = fopen("/proc/self/status", "r");
  char line[256];
  long kb = -1;
  size_t k = strlen(key);
  while (f && fgets(line, sizeof line, f))
    if (!strncmp(line, key, k) && line[k] == ':') kb = atol(line + k + 1);
  if (f) fclose(f);
  return kb < 0 ? -1 : kb * 1024;
}

static double now(void)
{
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
  if (argc == 5 && !strcmp(argv[1], "gen")) {
    long n = atol(argv[3]);
    int grid = !strcmp(argv[2], "grid");
    long np = grid ? n * n * n : n;
    FILE *f = fopen(argv[4], "w");
    if (!f || n <= 0) return 2;
    fprintf(f, "%ld 3 0 0\n", np);
    unsigned long long s = 88172645463325252ull;
    for (long i = 0; i < np; i++) {
      double p[3];
      if (grid) {
        p[0] = (double)(i % n);
        p[1] = (double)((i / n) % n);
        p[2] = (double)(i / (n * n));
      } else
        for (int k = 0; k < 3; k++) {
          s ^= s << 13;
          s ^= s >> 7;
          s ^= s << 17;
          p[k] = (double)(s >> 11) / 9007199254740992.0;
        }
      fprintf(f, "%ld %.17g %.17g %.17g\n", i + 1, p[0], p[1], p[2]);
    }
    return fclose(f) ? 1 : 0;
  }
  if (argc != 3 || strcmp(argv[1], "run")) {
    fprintf(stderr, "usage: worker_dtbench gen random|grid N OUT.node | run IN.node\n");
    return 2;
  }
  FILE *f = fopen(argv[2], "r");
  long n;
  int dim, na, nb;
  if (!f || fscanf(f, "%ld %d %d %d", &n, &dim, &na, &nb) != 4 || dim != 3 || n < 4 ||
      n > 100000000) {
    fprintf(stderr, "worker_dtbench: cannot read %s\n", argv[2]);
    return 1;
  }
  double *p = malloc((size_t)n * 3 * sizeof *p);
  for (long i = 0; i < n; i++) {
    long id;
    if (fscanf(f, "%ld %lf %lf %lf", &id, p + 3 * i, p + 3 * i + 1, p + 3 * i + 2) != 4) return 1;
    for (int k = 0; k < na + (nb ? 1 : 0); k++) {
      double dummy;
      if (fscanf(f, "%lf", &dummy) != 1) return 1;
    }
  }
  fclose(f);
  struct dt3 d;
  char err[256];
  FILE *cr = fopen("/proc/self/clear_refs", "w"); /* "5": reset the peak RSS to the current */
  if (cr) {
    fputs("5", cr);
    fclose(cr);
  }
  long rss0 = status_bytes("VmRSS");
  double t0 = now();
  clock_t c0 = clock();
  if (dt3_init(&d, (int)n)) return 3;
  int rc = dt3_build(&d, p, (int)n, NULL, err, sizeof err);
  double t1 = now(), cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
  if (rc) {
    fprintf(stderr, "worker_dtbench: %s\n", err);
    return 1;
  }
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  long hwm = status_bytes("VmHWM");
  printf("points %ld tets %d seconds %.3f cpu %.3f rss %ld kernel_bytes %ld slots %d "
         "exact_insphere %lu sos %lu\n",
         n, dt3_count_finite(&d), t1 - t0, cpu, ru.ru_maxrss * 1024L,
         hwm > 0 && rss0 > 0 ? hwm - rss0 : -1, d.nt, pred_stats.insphere_exact,
         pred_stats.insphere_sos);
  dt3_free(&d);
  free(p);
  return 0;
}
