/* Unit tests for server/recover.c, on crash states built by hand in a temporary data directory:
 * a new instance's row whose file is torn, zero-filled or short is removed with its file; a
 * replacement not acknowledged (under its other name) goes and the replaced instance stays; a
 * replaced file left behind goes; a final file without a row goes; a row whose name did not
 * survive goes; after a version-2 binary's crash a replaced file with a stale row updates the
 * row; a SHA-256 row of version 1 with an intact file is kept and given its XXH3-128; the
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
#include <openssl/evp.h>
#include <sqlite3.h>
#include <unistd.h>

#include "idx_sqlite.h"
#include "recover.h"
#include "schema.h"
#include "tp_err.h"
#include "tp_test.h"

static char dir[64], data[128], dbp[160], err[512];

static int setup(void **state)
{
  (void)state;
  if (tp_test_mkdtemp(dir, sizeof dir, "recover-test")) return -1;
  snprintf(data, sizeof data, "%s/data", dir);
  snprintf(dbp, sizeof dbp, "%s/index.sqlite", data);
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  return tp_test_rmtree(dir);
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

/* Writes len bytes of text (repeated) straight at rel, as a crash may leave a file whose name
 * reached the disk before its data: no tmp file, no fsync. */
static void put_raw(struct store *st, const char *rel, const char *text, size_t len)
{
  char abs[STORE_PATH_MAX];
  assert_int_equal(store_abs_path(st, rel, abs, sizeof abs), 0);
  FILE *f = fopen(abs, "wb");
  assert_non_null(f);
  for (size_t i = 0; i < len; i++) fputc(text[i % strlen(text)], f);
  fclose(f);
}

/* Hash and size the text would have as a file (through a scratch file of the store). */
static void hash_of(struct store *st, const char *text, char hash[STORE_HASH_HEX], int64_t *size)
{
  char tmp[STORE_PATH_MAX];
  assert_int_equal(store_tmp_path(st, tmp, sizeof tmp), 0);
  FILE *f = fopen(tmp, "wb");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
  assert_int_equal(store_hash_file(tmp, size, hash), 0);
  unlink(tmp);
}

static void set_mtime_old(struct store *st, const char *rel)
{
  char abs[STORE_PATH_MAX];
  assert_int_equal(store_abs_path(st, rel, abs, sizeof abs), 0);
  struct timeval tv[2];
  gettimeofday(&tv[0], NULL);
  tv[0].tv_sec -= 86400;
  tv[1] = tv[0];
  assert_int_equal(utimes(abs, tv), 0);
}

static void set_user_version(int v)
{
  sqlite3 *db;
  char sql[64];
  snprintf(sql, sizeof sql, "PRAGMA user_version = %d", v);
  assert_int_equal(sqlite3_open(dbp, &db), SQLITE_OK);
  assert_int_equal(sqlite3_exec(db, sql, NULL, NULL, NULL), SQLITE_OK);
  sqlite3_close(db);
}

/* The crash states of the version-3 order (see recover.h), built by hand. */
static void crash_states(void **state)
{
  (void)state;
  struct store *st;
  struct idx *ix;
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_false(store_was_clean(st));  /* a fresh directory has no marker */
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 0);
  char rel_a[STORE_PATH_MAX], rel_c[STORE_PATH_MAX], rel_t[STORE_PATH_MAX];
  char rel_s[STORE_PATH_MAX], rel_p[STORE_PATH_MAX], rel_q[STORE_PATH_MAX], alt_p[STORE_PATH_MAX], alt_q[STORE_PATH_MAX];
  char ha[STORE_HASH_HEX], hc[STORE_HASH_HEX], ht[STORE_HASH_HEX], hp[STORE_HASH_HEX], hq[STORE_HASH_HEX];
  int64_t sa, sc, stn, sp, sq;
  place(st, "1.2.7.1.1", "indexed", rel_a, ha, &sa);
  index_row(ix, "1.2.7.1.1", rel_a, ha, sa);
  /* a new instance whose row committed and whose name survived, but not its data: the file
   * has the right size and zeros (the blocks were never written) */
  const char *content = "the new instance's bytes";
  hash_of(st, content, ht, &stn);
  assert_int_equal(store_rel_path("1.2.7", "1.2.7.1", "1.2.7.1.5", rel_t, sizeof rel_t), 0);
  index_row(ix, "1.2.7.1.5", rel_t, ht, stn);
  put_raw(st, rel_t, "\0", 0);
  {
    char abs[STORE_PATH_MAX];
    assert_int_equal(store_abs_path(st, rel_t, abs, sizeof abs), 0);
    assert_int_equal(truncate(abs, stn), 0);
  }
  /* ... and one whose file is short (only its first bytes reached the disk) */
  assert_int_equal(store_rel_path("1.2.7", "1.2.7.1", "1.2.7.1.6", rel_s, sizeof rel_s), 0);
  index_row(ix, "1.2.7.1.6", rel_s, ht, stn);
  put_raw(st, rel_s, content, 7);
  place(st, "1.2.7.1.3", "never indexed", rel_c, hc, &sc); /* crash before the commit */
  /* committed while the new name was being fsynced; the name did not survive */
  index_row(ix, "1.2.7.1.4", "dicom/1.2.7/1.2.7.1/1.2.7.1.4.dcm", ha, sa);
  /* a row whose directory does not exist either: not this crash's doing, only reported */
  index_row(ix, "1.2.8.1.1", "dicom/1.2.8/1.2.8.1/1.2.8.1.1.dcm", ha, sa);
  /* a replacement complete under its other name, the row still the replaced file's (crash
   * before the row update): the replaced instance stays, the replacement goes */
  place(st, "1.2.7.1.7", "replaced", rel_p, hp, &sp);
  index_row(ix, "1.2.7.1.7", rel_p, hp, sp);
  set_mtime_old(st, rel_p);
  assert_int_equal(store_rel_path_alt("1.2.7", "1.2.7.1", "1.2.7.1.7", alt_p, sizeof alt_p), 0);
  put_raw(st, alt_p, "the replacement", 15);
  /* a replacement whose row update committed; the replaced file (old) was not unlinked yet */
  assert_int_equal(store_rel_path("1.2.7", "1.2.7.1", "1.2.7.1.8", rel_q, sizeof rel_q), 0);
  assert_int_equal(store_rel_path_alt("1.2.7", "1.2.7.1", "1.2.7.1.8", alt_q, sizeof alt_q), 0);
  put_raw(st, rel_q, "the replaced one", 16);
  set_mtime_old(st, rel_q);
  hash_of(st, "its replacement", hq, &sq);
  put_raw(st, alt_q, "its replacement", 15);
  index_row(ix, "1.2.7.1.8", alt_q, hq, sq);
  struct recover_stats rs;
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.rows_torn, 2);
  assert_int_equal(rs.orphans_removed, 3);   /* never indexed, the unacknowledged replacement, the replaced file */
  assert_int_equal(rs.rows_fixed, 0);
  assert_int_equal(rs.rows_removed, 1);
  assert_int_equal(rs.rows_missing_file, 1);
  assert_int_equal(rs.rows_upgraded, 0);
  assert_int_equal(rs.rows_checked, 7);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.7.1.5", &f), TP_ENOENT);
  assert_int_equal(idx_find(ix, "1.2.7.1.6", &f), TP_ENOENT);
  assert_false(exists(st, rel_t));
  assert_false(exists(st, rel_s));
  assert_int_equal(idx_find(ix, "1.2.7.1.4", &f), TP_ENOENT);
  assert_int_equal(idx_find(ix, "1.2.8.1.1", &f), 0);
  assert_true(exists(st, rel_a));
  assert_false(exists(st, rel_c));
  assert_int_equal(idx_find(ix, "1.2.7.1.7", &f), 0);
  assert_string_equal(f.hash, hp);
  assert_string_equal(f.path, rel_p);
  assert_true(exists(st, rel_p));
  assert_false(exists(st, alt_p));
  assert_int_equal(idx_find(ix, "1.2.7.1.8", &f), 0);
  assert_string_equal(f.path, alt_q);
  assert_true(exists(st, alt_q));
  assert_false(exists(st, rel_q));
  struct idx_counts cn;
  assert_int_equal(idx_counts(ix, &cn), 0);
  assert_int_equal(cn.instances, 4);  /* 1.2.7.1.1, .7, .8 and the reported 1.2.8.1.1 */
  /* a second run finds nothing to do */
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.orphans_removed + rs.rows_fixed + rs.rows_removed + rs.rows_torn, 0);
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

/* A crash of a version-2 binary: its replacement took the old name (fsynced first) and the row
 * was not updated yet. The file is complete: the row is updated to it, not removed. */
static void legacy_replaced_row(void **state)
{
  (void)state;
  struct store *st;
  struct idx *ix;
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  char rel_b[STORE_PATH_MAX], hb[STORE_HASH_HEX], hn[STORE_HASH_HEX];
  int64_t sb, sn;
  place(st, "1.2.7.1.2", "old", rel_b, hb, &sb);
  index_row(ix, "1.2.7.1.2", rel_b, hb, sb);
  idx_close(ix);
  set_user_version(2);
  place(st, "1.2.7.1.2", "new content", rel_b, hn, &sn);  /* replaced, crash before the row update */
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), 2);
  struct recover_stats rs;
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.rows_fixed, 1);
  assert_int_equal(rs.rows_torn + rs.rows_removed + rs.orphans_removed, 0);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.7.1.2", &f), 0);
  assert_string_equal(f.hash, hn);
  assert_true(exists(st, rel_b));
  idx_close(ix);
  /* reopened at the current version, the same state would be a torn new file: the version decides */
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  assert_int_equal(idx_schema_from(ix), schema_version());
  idx_close(ix);
  store_free(st);
}

static void sha256_hex(const char *text, char hex[65])
{
  unsigned char md[32];
  unsigned n = 0;
  assert_int_equal(EVP_Digest(text, strlen(text), md, &n, EVP_sha256(), NULL), 1);
  for (int i = 0; i < 32; i++) snprintf(hex + 2 * i, 3, "%02x", md[i]);
}

/* Rows of schema version 1 carry SHA-256: an intact file is kept and its row given the
 * XXH3-128 (not a fix, not a removal); a file that differs from such a row is reported only. */
static void old_hash_kind(void **state)
{
  (void)state;
  struct store *st;
  struct idx *ix;
  assert_int_equal(store_open(data, &st, err, sizeof err), 0);
  assert_int_equal(idx_sqlite_open(dbp, &ix, err, sizeof err), 0);
  char rel_o[STORE_PATH_MAX], rel_d[STORE_PATH_MAX], ho[STORE_HASH_HEX], hd[STORE_HASH_HEX], sha[65], shad[65];
  int64_t so, sd;
  place(st, "1.2.7.1.9", "written by version 1", rel_o, ho, &so);
  sha256_hex("written by version 1", sha);
  index_row(ix, "1.2.7.1.9", rel_o, sha, so);
  place(st, "1.2.7.1.10", "changed behind it!!!", rel_d, hd, &sd);
  sha256_hex("written by version 1", shad);  /* same size, other bytes */
  assert_int_equal(sd, so);
  index_row(ix, "1.2.7.1.10", rel_d, shad, sd);
  struct recover_stats rs;
  assert_int_equal(recover_run(st, ix, 600.0, &rs), 0);
  assert_int_equal(rs.rows_upgraded, 1);
  assert_int_equal(rs.rows_mismatch, 1);
  assert_int_equal(rs.rows_fixed + rs.rows_removed + rs.rows_torn + rs.orphans_removed, 0);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.7.1.9", &f), 0);
  assert_string_equal(f.hash, ho);  /* XXH3-128 of the file now */
  assert_int_equal(strlen(f.hash), 32);
  assert_true(exists(st, rel_o));
  assert_int_equal(idx_find(ix, "1.2.7.1.10", &f), 0);
  assert_string_equal(f.hash, shad);  /* left as it was */
  assert_true(exists(st, rel_d));
  idx_close(ix);
  store_free(st);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(crash_states, setup, teardown),
    cmocka_unit_test_setup_teardown(legacy_replaced_row, setup, teardown),
    cmocka_unit_test_setup_teardown(old_hash_kind, setup, teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
