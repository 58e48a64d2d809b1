/* Unit tests for server/recover.c: after an unclean stop, a final file without a row is removed,
 * a row whose file was replaced is updated to the file, indexed files are kept, and the
 * clean-stop marker of the store decides whether recovery is needed. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <cmocka.h>

#include "../../server/idx_sqlite.h"
#include "../../server/recover.h"
#include "tp_err.h"

static char dir[64], data[128], dbp[160], err[512];

static int setup(void **state)
{
  (void)state;
  snprintf(dir, sizeof dir, "/tmp/tp-recover-test.XXXXXX");
  if (!mkdtemp(dir)) return -1;
  snprintf(data, sizeof data, "%s/data", dir);
  snprintf(dbp, sizeof dbp, "%s/index.sqlite", data);
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  char cmd[128];
  snprintf(cmd, sizeof cmd, "rm -rf '%s'", dir);
  return system(cmd) == 0 ? 0 : -1;
}

/* Writes text as the final file of (study, series, sop) through the store; returns its hash. */
static void place(struct store *st, const char *sop, const char *text, char rel[STORE_PATH_MAX],
                  char hash[STORE_HASH_HEX], int64_t *size)
{
  char tmp[STORE_PATH_MAX];
  assert_int_equal(store_tmp_path(st, tmp, sizeof tmp), 0);
  FILE *f = fopen(tmp, "wb");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
  assert_int_equal(store_seal(tmp, size, hash, err, sizeof err), 0);
  assert_int_equal(store_rel_path("1.2.7", "1.2.7.1", sop, rel, STORE_PATH_MAX), 0);
  assert_int_equal(store_place(st, tmp, rel, err, sizeof err), 0);
}

static void index_row(struct idx *ix, const char *sop, const char *rel, const char *hash, int64_t size)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  struct idx_instance in;
  memset(&in, 0, sizeof in);
  in.study_uid = "1.2.7";
  in.series_uid = "1.2.7.1";
  in.sop_uid = sop;
  in.sop_class_uid = "1.2.840.10008.5.1.4.1.1.2";
  in.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  in.path = rel;
  in.size = size;
  in.hash = hash;
  in.received_at = (double)tv.tv_sec;
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
}

static int exists(struct store *st, const char *rel)
{
  char abs[STORE_PATH_MAX];
  struct stat sb;
  assert_int_equal(store_abs_path(st, rel, abs, sizeof abs), 0);
  return stat(abs, &sb) == 0;
}

static void orphans_and_replaced_rows(void **state)
{
  (void)state;
  struct store *st;
  struct idx *ix;
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_false(store_was_clean(st));  /* a fresh directory has no marker */
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  char rel_a[STORE_PATH_MAX], rel_b[STORE_PATH_MAX], rel_c[STORE_PATH_MAX];
  char ha[STORE_HASH_HEX], hb[STORE_HASH_HEX], hc[STORE_HASH_HEX];
  int64_t sa, sb, sc;
  place(st, "1.2.7.1.1", "indexed", rel_a, ha, &sa);
  index_row(ix, "1.2.7.1.1", rel_a, ha, sa);
  place(st, "1.2.7.1.2", "old", rel_b, hb, &sb);
  index_row(ix, "1.2.7.1.2", rel_b, hb, sb);
  place(st, "1.2.7.1.2", "new content", rel_b, hb, &sb);  /* replaced, crash before the row update */
  place(st, "1.2.7.1.3", "never indexed", rel_c, hc, &sc); /* crash before the commit */
  /* committed while the new name was being fsynced; the name did not survive */
  index_row(ix, "1.2.7.1.4", "dicom/1.2.7/1.2.7.1/1.2.7.1.4.dcm", ha, sa);
  /* a row whose directory does not exist either: not this crash's doing, only reported */
  index_row(ix, "1.2.8.1.1", "dicom/1.2.8/1.2.8.1/1.2.8.1.1.dcm", ha, sa);
  struct recover_stats rs;
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.orphans_removed, 1);
  assert_int_equal(rs.rows_fixed, 1);
  assert_int_equal(rs.rows_removed, 1);
  assert_int_equal(rs.rows_missing_file, 1);
  assert_int_equal(rs.rows_checked, 4);
  struct idx_found gone;
  assert_int_equal(idx_find(ix, "1.2.7.1.4", &gone), TP_ENOENT);
  assert_int_equal(idx_find(ix, "1.2.8.1.1", &gone), 0);
  assert_true(exists(st, rel_a));
  assert_true(exists(st, rel_b));
  assert_false(exists(st, rel_c));
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.7.1.2", &f), 0);
  assert_string_equal(f.hash, hb);
  /* a second run finds nothing to do */
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.orphans_removed + rs.rows_fixed + rs.rows_removed, 0);
  idx_close(ix);
  assert_int_equal(store_mark_clean(st), 0);
  store_free(st);
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_true(store_was_clean(st));
  store_free(st);
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_false(store_was_clean(st));  /* the marker is consumed at open */
  store_free(st);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(orphans_and_replaced_rows, setup, teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
