/* tp_test: what the cmocka programs of tests/unit share: a temporary directory per program (made
 * under /tmp, removed with everything below it), the paths of the shared test data and of the
 * checkout, and a seeded random generator for synthetic inputs.
 *
 * Header-only (static inline): the Makefile builds each tests/unit/server_*.c and worker_*.c as
 * one program, so a helper .c would need a rule of its own in every link; a header needs none.
 * Tests run from the checkout's root (tests/run.sh cds there), which the relative defaults below
 * assume. A test that reads the shared data also says "needs: shared-data" in its first lines,
 * so that tests/run.sh skips it, counted as not run, when the data is missing. */
#ifndef TP_TEST_H
#define TP_TEST_H

#include <errno.h>
#include <ftw.h>
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/stat.h>

/* Makes a new directory /tmp/tp-NAME.XXXXXX and writes its path to dir (n bytes). Returns 0, or
 * -1 when the path does not fit or the directory cannot be made. */
static inline int tp_test_mkdtemp(char *dir, size_t n, const char *name)
{
  int len = snprintf(dir, n, "/tmp/tp-%s.XXXXXX", name);
  if (len < 0 || (size_t)len >= n) return -1;
  return mkdtemp(dir) ? 0 : -1;
}

static inline int tp_test__remove(const char *path, const struct stat *sb, int flag, struct FTW *ftw)
{
  (void)sb;
  (void)flag;
  (void)ftw;
  return remove(path);
}

/* Removes dir and everything below it, depth first; a symbolic link is removed, never followed
 * (the HTTP tests plant links that point outside the directory). Returns 0, or -1 when anything
 * could not be removed. No shell: a path is never parsed as a command. */
static inline int tp_test_rmtree(const char *dir)
{
  return nftw(dir, tp_test__remove, 16, FTW_DEPTH | FTW_PHYS) == 0 ? 0 : -1;
}

/* The program's temporary directory, for tests that need one and nothing else set up (its path
 * valid between tp_test_dir_setup and tp_test_dir_teardown). */
#define TP_TEST_DIR_MAX 64 /* /tmp/tp-NAME.XXXXXX: short, so that paths below it fit small buffers */
static inline char *tp_test_dir(void)
{
  static char dir[TP_TEST_DIR_MAX];
  return dir;
}

/* cmocka setup and teardown, for a group or for each test, of tp_test_dir():
 * /tmp/tp-PROGRAM.XXXXXX made, then removed with everything below it. */
static inline int tp_test_dir_setup(void **state)
{
  (void)state;
  return tp_test_mkdtemp(tp_test_dir(), TP_TEST_DIR_MAX, program_invocation_short_name);
}

static inline int tp_test_dir_teardown(void **state)
{
  (void)state;
  return tp_test_rmtree(tp_test_dir());
}

/* The shared test data: $TP_SHARED when set and not empty, else ../shared/data (beside the
 * checkout, as tests/run.sh expects it). */
static inline const char *tp_test_shared(void)
{
  const char *s = getenv("TP_SHARED");
  return s && *s ? s : "../shared/data";
}

/* tp_test_shared()/rel, in one of 8 static buffers used in turn, so that up to 8 such paths can
 * be live at once (the arguments of one call, an array of file names). Not thread-safe. */
static inline const char *tp_test_data(const char *rel)
{
  static char buf[8][1200];
  static unsigned n;
  char *b = buf[n++ & 7];
  snprintf(b, sizeof buf[0], "%s/%s", tp_test_shared(), rel);
  return b;
}

/* The checkout's root: $TP_ROOT (tests/run.sh sets it), else the working directory. */
static inline const char *tp_test_root(void)
{
  const char *r = getenv("TP_ROOT");
  return r && *r ? r : ".";
}

/* Uniform in (0, 1) from a 64-bit linear congruential generator (Knuth's MMIX constants) on the
 * caller's state: the same sequence from the same seed on every machine, so a synthetic input,
 * and with it the test's outcome, is fixed. */
static inline double tp_test_urand(uint64_t *state)
{
  *state = *state * 6364136223846793005ULL + 1442695040888963407ULL;
  return ((*state >> 11) + 0.5) / 9007199254740992.0;
}

/* Standard normal (Box-Muller) from two tp_test_urand draws, the first for the radius. */
static inline double tp_test_nrand(uint64_t *state)
{
  double u = tp_test_urand(state), v = tp_test_urand(state);
  return sqrt(-2 * log(u)) * cos(2 * M_PI * v);
}

#endif
