/* Unit tests for server/ingest.c: the refusal statuses and ErrorComments, the pixel length
 * rule, free space, and the duplicate rule (identical, keep, replace); and the receiver's
 * `sync: filesystem` path (server/store.c store_writer_close / store_syncfs, server/ingest.c
 * ingest_commit_unsynced): the file written through a store_writer is placed under dicom/,
 * indexed with the size and XXH3-128 of the bytes written, tmp/ is left empty, and the syncfs
 * descriptor is consumed on every path (stored, duplicate identical, duplicate kept, replaced,
 * refused UID): no descriptor leaks, counted in /proc/self/fd. On a real store and index in a
 * temporary directory (no network). */
#include <dirent.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <cmocka.h>

#include "idx_sqlite.h"
#include "ingest.h"
#include "tp_err.h"
#include "tp_test.h"

static char dir[64], data[128], dbp[160], err[512];
static struct store *st;
static struct idx *ix;

static int setup(void **state)
{
  (void)state;
  if (tp_test_mkdtemp(dir, sizeof dir, "ingest-test")) return -1;
  snprintf(data, sizeof data, "%s/data", dir);
  snprintf(dbp, sizeof dbp, "%s/index.sqlite", data);
  if (store_open(data, &st, err, sizeof err)) return -1;
  if (idx_sqlite_open(dbp, &ix, err, sizeof err)) return -1;
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  idx_close(ix);
  store_free(st);
  return tp_test_rmtree(dir);
}

static struct ingest_attrs good(const char *sop)
{
  struct ingest_attrs a;
  memset(&a, 0, sizeof a);
  a.cmd_sop_class = a.sop_class = "1.2.840.10008.5.1.4.1.1.4";
  a.cmd_sop_uid = a.sop_uid = sop;
  a.study_uid = "1.2.99";
  a.series_uid = "1.2.99.1";
  a.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  a.rows = 4;
  a.columns = 3;
  a.samples_per_pixel = 1;
  a.bits_allocated = 16;
  a.has_pixel_data = 1;
  a.pixel_length = 24;
  a.dataset_bytes = 200;
  return a;
}

static void write_tmp(struct ingest *g, char *tmp, size_t n, const char *text)
{
  assert_int_equal(ingest_tmp_path(g, tmp, n), 0);
  FILE *f = fopen(tmp, "wb");
  assert_non_null(f);
  fputs(text, f);
  fclose(f);
}

static void refusals(void **state)
{
  (void)state;
  struct ingest *g;
  struct ingest_opts o = {0, 0};
  assert_int_equal(ingest_new(ix, st, &o, &g), 0);
  struct ingest_result r;
  struct ingest_attrs a = good("1.2.99.1.1");
  assert_int_equal(ingest_check(g, &a, &r), 0);
  assert_int_equal(r.status, INGEST_SUCCESS);

  a = good("1.2.99.1.1");
  a.series_uid = "../../../../tmp/pwned";
  assert_int_equal(ingest_check(g, &a, &r), TP_EUID);
  assert_int_equal(r.status, 0xC000);
  assert_string_equal(r.comment, "invalid SeriesInstanceUID (not only digits and dots)");

  a = good("1.2.99.1.1");
  a.study_uid = "";
  assert_int_equal(ingest_check(g, &a, &r), TP_EMISSING);
  assert_int_equal(r.status, 0xC000);
  assert_string_equal(r.comment, "StudyInstanceUID missing or empty");

  a = good("");
  assert_int_equal(ingest_check(g, &a, &r), TP_EMISSING);
  assert_int_equal(r.status, 0xC000);

  a = good("1.2.99.1.1");
  a.sop_class = NULL;
  assert_int_equal(ingest_check(g, &a, &r), TP_EMISSING);
  assert_string_equal(r.comment, "SOPClassUID missing or empty");

  a = good("1.2.99.1.1");
  a.cmd_sop_uid = "1.2.99.1.2";
  assert_int_equal(ingest_check(g, &a, &r), TP_EMISMATCH);
  assert_int_equal(r.status, 0xA900);
  assert_string_equal(r.comment, "SOPInstanceUID differs from the C-STORE command");

  a = good("1.2.99.1.1");
  a.cmd_sop_class = "1.2.840.10008.5.1.4.1.1.2";
  assert_int_equal(ingest_check(g, &a, &r), TP_EMISMATCH);
  assert_int_equal(r.status, 0xA900);

  a = good("1.2.99.1.1");
  a.rows = 8;  /* needs 48 bytes, has 24: the rows-mismatch case */
  assert_int_equal(ingest_check(g, &a, &r), TP_EPIXEL);
  assert_int_equal(r.status, 0xA900);
  assert_string_equal(r.comment, "pixel data 24 bytes, attributes need 48");
  a.pixel_encapsulated = 1;  /* compressed: length not checked */
  assert_int_equal(ingest_check(g, &a, &r), 0);

  a = good("1.2.99.1.1");
  a.frames = 2;
  assert_int_equal(ingest_expected_pixel_bytes(&a), 48);
  a.bits_allocated = 1;
  assert_int_equal(ingest_expected_pixel_bytes(&a), 3);
  a.rows = 0;
  assert_int_equal(ingest_expected_pixel_bytes(&a), 0);
  a.pixel_encapsulated = 0;
  assert_int_equal(ingest_check(g, &a, &r), TP_EPIXEL);
  ingest_free(g);

  /* free space below min_free_mb: refused with 0xA700 */
  o.min_free_mb = INT64_MAX / 4;
  assert_int_equal(ingest_new(ix, st, &o, &g), 0);
  a = good("1.2.99.1.1");
  assert_int_equal(ingest_check(g, &a, &r), TP_ENOSPC);
  assert_int_equal(r.status, 0xA700);
  assert_non_null(strstr(r.comment, "disk nearly full"));
  ingest_free(g);
  struct idx_counts c;
  assert_int_equal(idx_counts(ix, &c), 0);
  assert_int_equal(c.instances, 0);
  assert_int_equal(store_tmp_count(st), 0);
}

static void duplicates(void **state)
{
  (void)state;
  struct ingest *keep, *repl;
  struct ingest_opts ok = {0, 0}, orp = {0, 1};
  assert_int_equal(ingest_new(ix, st, &ok, &keep), 0);
  assert_int_equal(ingest_new(ix, st, &orp, &repl), 0);
  struct ingest_attrs a = good("1.2.99.1.7");
  struct ingest_result r;
  char tmp[STORE_PATH_MAX], abs[STORE_PATH_MAX], hash[STORE_HASH_HEX];
  int64_t size;
  write_tmp(keep, tmp, sizeof tmp, "first");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.outcome, INGEST_STORED);
  assert_string_equal(r.path, "dicom/1.2.99/1.2.99.1/1.2.99.1.7.dcm");
  assert_int_equal(store_abs_path(st, r.path, abs, sizeof abs), 0);

  write_tmp(keep, tmp, sizeof tmp, "first");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.status, INGEST_SUCCESS);
  assert_int_equal(r.outcome, INGEST_DUP_SAME);

  write_tmp(keep, tmp, sizeof tmp, "second");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.status, INGEST_SUCCESS);
  assert_int_equal(r.outcome, INGEST_DUP_KEPT);
  assert_int_equal(store_hash_file(abs, &size, hash), 0);
  assert_int_equal(size, 5);  /* still "first" */

  /* equal hashes are not enough: the stored file is changed behind the index (so its row's
   * hash is that of "first", as a crafted collision would have it) and "first" is sent again:
   * the bytes differ, so it is not an identical duplicate (kept, logged) */
  FILE *fp = fopen(abs, "wb");
  assert_non_null(fp);
  fputs("fixed", fp);
  fclose(fp);
  write_tmp(keep, tmp, sizeof tmp, "first");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.outcome, INGEST_DUP_KEPT);
  /* an old row's SHA-256 (schema version 1): the bytes decide */
  struct idx_found f0;
  assert_int_equal(idx_find(ix, "1.2.99.1.7", &f0), 0);
  assert_int_equal(idx_set_file(ix, "1.2.99.1.7", 5, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"), 0);
  write_tmp(keep, tmp, sizeof tmp, "fixed");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.outcome, INGEST_DUP_SAME);
  write_tmp(keep, tmp, sizeof tmp, "fixes");
  assert_int_equal(ingest_commit(keep, &a, tmp, &r), 0);
  assert_int_equal(r.outcome, INGEST_DUP_KEPT);

  write_tmp(repl, tmp, sizeof tmp, "second");
  assert_int_equal(ingest_commit(repl, &a, tmp, &r), 0);
  assert_int_equal(r.outcome, INGEST_REPLACED);
  /* a replacement takes the other name (<sop>.r.dcm); the replaced file is gone */
  assert_non_null(strstr(r.path, "/1.2.99.1.7.r.dcm"));
  assert_int_equal(store_hash_file(abs, &size, hash), TP_ENOENT);
  assert_int_equal(store_abs_path(st, r.path, abs, sizeof abs), 0);
  assert_int_equal(store_hash_file(abs, &size, hash), 0);
  assert_int_equal(size, 6);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.99.1.7", &f), 0);
  assert_string_equal(f.hash, hash);
  struct idx_counts c;
  assert_int_equal(idx_counts(ix, &c), 0);
  assert_int_equal(c.instances, 1);
  assert_int_equal(store_tmp_count(st), 0);  /* every tmp file consumed */
  ingest_free(keep);
  ingest_free(repl);
}

static int open_fds(void)
{
  DIR *d = opendir("/proc/self/fd");
  int n = 0;
  if (!d) return -1;
  while (readdir(d)) n++;
  closedir(d);
  return n;
}

static struct ingest_attrs attrs(const char *sop, const char *series)
{
  struct ingest_attrs a;
  memset(&a, 0, sizeof a);
  a.cmd_sop_class = a.sop_class = "1.2.840.10008.5.1.4.1.1.4";
  a.cmd_sop_uid = a.sop_uid = sop;
  a.study_uid = "1.2.98";
  a.series_uid = series;
  a.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  return a;
}

/* Writes text in pieces (one of them large enough to bypass the writer's buffer) through a
 * store_writer and closes it without fsync: tmp path, size, hash and the sync descriptor. */
static int write_unsynced(char *tmp, size_t n, const char *text, size_t big, int64_t *size, char hash[STORE_HASH_HEX])
{
  struct store_writer *w;
  assert_int_equal(store_writer_open(st, 1, &w, tmp, n), 0);
  assert_int_equal(store_writer_write(w, text, strlen(text)), 0);
  char *pad = malloc(big);
  assert_non_null(pad);
  memset(pad, 'x', big);
  assert_int_equal(store_writer_write(w, pad, big), 0);
  free(pad);
  assert_int_equal(store_writer_write(w, text, strlen(text)), 0);
  int fd = -1;
  assert_int_equal(store_writer_close(w, size, hash, &fd, err, sizeof err), 0);
  assert_true(fd >= 0);
  assert_int_equal(*size, (int64_t)(2 * strlen(text) + big));
  return fd;
}

static void stored_and_no_leak(void **state)
{
  (void)state;
  struct ingest *g;
  struct ingest_opts o = {0, 0};
  assert_int_equal(ingest_new(ix, st, &o, &g), 0);
  int fds0 = open_fds();
  char tmp[STORE_PATH_MAX], hash[STORE_HASH_HEX], fhash[STORE_HASH_HEX];
  int64_t size = 0, fsize = 0;
  struct ingest_result r;

  /* a new instance: placed, indexed with the writer's size and hash (those of the file) */
  struct ingest_attrs a = attrs("1.2.98.1.1", "1.2.98.1");
  int fd = write_unsynced(tmp, sizeof tmp, "first", 100000, &size, hash);
  assert_int_equal(ingest_commit_unsynced(g, &a, tmp, size, hash, fd, &r), 0);
  assert_int_equal(r.status, INGEST_SUCCESS);
  assert_int_equal(r.outcome, INGEST_STORED);
  assert_string_equal(r.path, "dicom/1.2.98/1.2.98.1/1.2.98.1.1.dcm");
  char abs[STORE_PATH_MAX];
  assert_int_equal(store_abs_path(st, r.path, abs, sizeof abs), 0);
  assert_int_equal(store_hash_file(abs, &fsize, fhash), 0);
  assert_int_equal(fsize, size);
  assert_string_equal(fhash, hash);
  struct idx_found f;
  assert_int_equal(idx_find(ix, "1.2.98.1.1", &f), 0);
  assert_string_equal(f.hash, hash);
  struct stat sb;
  assert_int_not_equal(stat(tmp, &sb), 0);

  /* the same bytes again: unchanged */
  fd = write_unsynced(tmp, sizeof tmp, "first", 100000, &size, hash);
  assert_int_equal(ingest_commit_unsynced(g, &a, tmp, size, hash, fd, &r), 0);
  assert_int_equal(r.outcome, INGEST_DUP_SAME);

  /* different bytes, duplicates=keep: the first stays */
  fd = write_unsynced(tmp, sizeof tmp, "second", 70000, &size, hash);
  assert_int_equal(ingest_commit_unsynced(g, &a, tmp, size, hash, fd, &r), 0);
  assert_int_equal(r.outcome, INGEST_DUP_KEPT);
  assert_int_equal(idx_find(ix, "1.2.98.1.1", &f), 0);
  assert_string_not_equal(f.hash, hash);

  /* a UID that cannot become a file name: refused, nothing placed */
  struct ingest_attrs bad = attrs("1.2.98.1.2", "../../x");
  fd = write_unsynced(tmp, sizeof tmp, "bad", 40000, &size, hash);
  assert_int_not_equal(ingest_commit_unsynced(g, &bad, tmp, size, hash, fd, &r), 0);
  assert_int_equal(r.status, INGEST_CANNOT_PROCESS);
  assert_int_equal(idx_find(ix, "1.2.98.1.2", &f), TP_ENOENT);
  ingest_free(g);

  /* duplicates=replace: the new bytes replace the file and the row */
  struct ingest_opts ro = {0, 1};
  assert_int_equal(ingest_new(ix, st, &ro, &g), 0);
  fd = write_unsynced(tmp, sizeof tmp, "third", 50000, &size, hash);
  assert_int_equal(ingest_commit_unsynced(g, &a, tmp, size, hash, fd, &r), 0);
  assert_int_equal(r.outcome, INGEST_REPLACED);
  assert_int_equal(store_hash_file(abs, &fsize, fhash), TP_ENOENT);  /* the replaced name is gone */
  assert_int_equal(store_abs_path(st, r.path, abs, sizeof abs), 0);
  assert_int_equal(store_hash_file(abs, &fsize, fhash), 0);
  assert_string_equal(fhash, hash);
  assert_int_equal(idx_find(ix, "1.2.98.1.1", &f), 0);
  assert_string_equal(f.hash, hash);
  ingest_free(g);

  /* every descriptor was consumed; tmp/ is empty; a refused instance's descriptor is dropped */
  store_sync_drop(-1);
  assert_int_equal(open_fds(), fds0);
  assert_int_equal(store_tmp_count(st), 0);
}

static void abort_removes(void **state)
{
  (void)state;
  int fds0 = open_fds();
  char tmp[STORE_PATH_MAX];
  struct store_writer *w;
  assert_int_equal(store_writer_open(st, 0, &w, tmp, sizeof tmp), 0);
  assert_int_equal(store_writer_write(w, "partial", 7), 0);
  store_writer_abort(w);
  struct stat sb;
  assert_int_not_equal(stat(tmp, &sb), 0);
  assert_int_equal(open_fds(), fds0);
  /* store_syncfs on a descriptor of DATA succeeds and closes it */
  int64_t size;
  char hash[STORE_HASH_HEX];
  assert_int_equal(store_writer_open(st, 1, &w, tmp, sizeof tmp), 0);
  int fd = -1;
  assert_int_equal(store_writer_close(w, &size, hash, &fd, err, sizeof err), 0);
  assert_int_equal(size, 0);
  assert_string_equal(hash, "99aa06d3014798d86001c324468d497f");  /* XXH3-128 of nothing */
  assert_int_equal(store_syncfs(fd, err, sizeof err), 0);
  assert_int_equal(store_discard(tmp), 0);
  assert_int_equal(open_fds(), fds0);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(refusals, setup, teardown),
    cmocka_unit_test_setup_teardown(duplicates, setup, teardown),
    cmocka_unit_test_setup_teardown(stored_and_no_leak, setup, teardown),
    cmocka_unit_test_setup_teardown(abort_removes, setup, teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
