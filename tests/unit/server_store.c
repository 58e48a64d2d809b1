/* Unit tests for server/store.c: tmp paths, sealing (SHA-256 and size), durable placement,
 * paths only from valid UIDs, and the start-up cleanup of DATA/tmp. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>
#include <cmocka.h>

#include "store.h"
#include "tp_err.h"
#include "tp_test.h"

static char err[512];

static void write_file(const char *path, const char *text)
{
  FILE *f = fopen(path, "wb");
  assert_non_null(f);
  assert_int_equal(fwrite(text, 1, strlen(text), f), strlen(text));
  assert_int_equal(fclose(f), 0);
}

static int exists(const char *path)
{
  struct stat sb;
  return stat(path, &sb) == 0;
}

static void open_creates_and_cleans_tmp(void **state)
{
  (void)state;
  char data[128], p[256];
  snprintf(data, sizeof data, "%s/data", tp_test_dir());
  struct store *s;
  assert_int_equal(store_open(data, &s, err, sizeof err), 0);
  snprintf(p, sizeof p, "%s/tmp", data);
  assert_true(exists(p));
  snprintf(p, sizeof p, "%s/dicom", data);
  assert_true(exists(p));
  /* leave partial files behind, as a crash would */
  char t1[STORE_PATH_MAX], t2[STORE_PATH_MAX];
  assert_int_equal(store_tmp_path(s, t1, sizeof t1), 0);
  assert_int_equal(store_tmp_path(s, t2, sizeof t2), 0);
  assert_string_not_equal(t1, t2);
  assert_int_equal(strncmp(t1, data, strlen(data)), 0);
  write_file(t1, "partial");
  write_file(t2, "partial");
  assert_int_equal(store_tmp_count(s), 2);
  store_free(s);
  assert_int_equal(store_open(data, &s, err, sizeof err), 0);
  assert_int_equal(store_tmp_count(s), 0);
  assert_false(exists(t1));
  store_free(s);
  store_free(NULL);
}

static void rel_paths_only_from_valid_uids(void **state)
{
  (void)state;
  char rel[STORE_PATH_MAX];
  assert_int_equal(store_rel_path("1.2", "1.2.3", "1.2.3.4", rel, sizeof rel), 0);
  assert_string_equal(rel, "dicom/1.2/1.2.3/1.2.3.4.dcm");
  assert_int_equal(store_rel_path("1.2", "../../../../tmp/pwned", "1.2.3.4", rel, sizeof rel), TP_EUID);
  assert_int_equal(store_rel_path("", "1.2.3", "1.2.3.4", rel, sizeof rel), TP_EMISSING);
  assert_int_equal(store_rel_path("1.2", "1.2.3", "/etc/passwd", rel, sizeof rel), TP_EUID);
  char tiny[8];
  assert_int_equal(store_rel_path("1.2", "1.2.3", "1.2.3.4", tiny, sizeof tiny), TP_EPATH);
}

static void seal_and_place(void **state)
{
  (void)state;
  char data[128];
  snprintf(data, sizeof data, "%s/data", tp_test_dir());
  struct store *s;
  assert_int_equal(store_open(data, &s, err, sizeof err), 0);
  char tmp[STORE_PATH_MAX], rel[STORE_PATH_MAX], abs[STORE_PATH_MAX], hash[STORE_HASH_HEX];
  int64_t size = 0;
  assert_int_equal(store_tmp_path(s, tmp, sizeof tmp), 0);
  write_file(tmp, "abc");
  assert_int_equal(store_seal(tmp, &size, hash, err, sizeof err), 0);
  assert_int_equal(size, 3);
  /* XXH3-128("abc"), canonical form, as `printf abc | xxhsum -H2` prints it */
  assert_string_equal(hash, "06b05ab6733a618578af5f94892f3950");
  assert_int_equal(store_rel_path("1.2", "1.2.3", "1.2.3.4", rel, sizeof rel), 0);
  assert_int_equal(store_place(s, tmp, rel, err, sizeof err), 0);
  assert_false(exists(tmp));
  assert_int_equal(store_abs_path(s, rel, abs, sizeof abs), 0);
  assert_true(exists(abs));
  assert_int_equal(store_hash_file(abs, &size, hash), 0);
  assert_string_equal(hash, "06b05ab6733a618578af5f94892f3950");
  /* placing again replaces atomically */
  assert_int_equal(store_tmp_path(s, tmp, sizeof tmp), 0);
  write_file(tmp, "abcd");
  assert_int_equal(store_seal(tmp, &size, hash, err, sizeof err), 0);
  assert_int_equal(store_place(s, tmp, rel, err, sizeof err), 0);
  assert_int_equal(store_hash_file(abs, &size, hash), 0);
  assert_int_equal(size, 4);
  assert_string_equal(hash, "8d6b60383dfa90c21be79eecd1b1353d");
  /* the series directory removed behind the store's back (it remembers it as existing): created
   * again, the file placed */
  char sdir[STORE_PATH_MAX];
  snprintf(sdir, sizeof sdir, "%s", abs);
  *strrchr(sdir, '/') = 0;
  assert_int_equal(unlink(abs), 0);
  assert_int_equal(rmdir(sdir), 0);
  assert_int_equal(store_tmp_path(s, tmp, sizeof tmp), 0);
  write_file(tmp, "abcd");
  assert_int_equal(store_seal(tmp, &size, hash, err, sizeof err), 0);
  assert_int_equal(store_place(s, tmp, rel, err, sizeof err), 0);
  assert_true(exists(abs));
  assert_false(exists(tmp));
  /* byte comparison: same bytes, different bytes of the same size, another size, no file */
  char other[STORE_PATH_MAX];
  assert_int_equal(store_tmp_path(s, other, sizeof other), 0);
  write_file(other, "abcd");
  assert_int_equal(store_same_content(abs, other), 1);
  write_file(other, "abce");
  assert_int_equal(store_same_content(abs, other), 0);
  write_file(other, "abc");
  assert_int_equal(store_same_content(abs, other), 0);
  assert_int_equal(store_discard(other), 0);
  assert_int_equal(store_same_content(abs, other), TP_EIO);
  /* a relative path that is not under dicom/ or climbs out is refused */
  assert_int_equal(store_tmp_path(s, tmp, sizeof tmp), 0);
  write_file(tmp, "x");
  assert_int_equal(store_place(s, tmp, "dicom/../../evil.dcm", err, sizeof err), TP_EPATH);
  assert_int_equal(store_place(s, tmp, "etc/evil.dcm", err, sizeof err), TP_EPATH);
  assert_int_equal(store_discard(tmp), 0);
  assert_int_equal(store_discard(tmp), 0);  /* already gone is fine */
  assert_int_equal(store_tmp_count(s), 0);
  int64_t mb = -1;
  assert_int_equal(store_free_mb(s, &mb), 0);
  assert_true(mb >= 0);
  assert_int_equal(store_seal("/nonexistent/x", &size, hash, err, sizeof err), TP_EIO);
  store_free(s);
}

static void writer_hashes_as_it_writes(void **state)
{
  (void)state;
  char data[128];
  snprintf(data, sizeof data, "%s/data", tp_test_dir());
  struct store *s;
  assert_int_equal(store_open(data, &s, err, sizeof err), 0);
  struct store_writer *w;
  char path[STORE_PATH_MAX], hash[STORE_HASH_HEX], again[STORE_HASH_HEX];
  int64_t size = 0, size2 = 0;
  assert_int_equal(store_writer_open(s, 0, &w, path, sizeof path), 0);
  /* anonymous (O_TMPFILE) while it is written, on this file system: no name in tmp/ yet */
  assert_false(exists(path));
  assert_int_equal(store_tmp_count(s), 0);
  /* more than the writer's buffer, in uneven pieces */
  static unsigned char big[700001];
  for (size_t i = 0; i < sizeof big; i++) big[i] = (unsigned char)(i * 31 + 7);
  assert_int_equal(store_writer_write(w, big, 3), 0);
  assert_int_equal(store_writer_write(w, big + 3, 400000), 0);
  assert_int_equal(store_writer_write(w, big + 400003, sizeof big - 400003), 0);
  assert_int_equal(store_writer_seal(w, &size, hash, err, sizeof err), 0);
  assert_true(exists(path));  /* named once complete and fsynced */
  assert_int_equal(size, (int64_t)sizeof big);
  assert_int_equal(store_hash_file(path, &size2, again), 0);
  assert_int_equal(size2, size);
  assert_string_equal(hash, again);  /* the hash is that of the bytes on disk */
  FILE *f = fopen(path, "rb");
  assert_non_null(f);
  static unsigned char back[sizeof big + 1];
  assert_int_equal(fread(back, 1, sizeof back, f), sizeof big);
  fclose(f);
  assert_memory_equal(back, big, sizeof big);
  /* store_writer_close needs a writer opened with its sync descriptor */
  int sfd = 0;
  assert_int_equal(store_writer_open(s, 0, &w, path, sizeof path), 0);
  assert_int_equal(store_writer_close(w, &size, hash, &sfd, err, sizeof err), TP_EINTERNAL);
  assert_int_equal(sfd, -1);
  assert_false(exists(path));
  assert_int_equal(store_writer_open(s, 0, &w, path, sizeof path), 0);
  assert_int_equal(store_writer_write(w, "x", 1), 0);
  store_writer_abort(w);
  assert_false(exists(path));
  store_writer_abort(NULL);
  assert_int_equal(store_discard(path), 0);
  store_free(s);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test_setup_teardown(open_creates_and_cleans_tmp, tp_test_dir_setup, tp_test_dir_teardown),
    cmocka_unit_test(rel_paths_only_from_valid_uids),
    cmocka_unit_test_setup_teardown(seal_and_place, tp_test_dir_setup, tp_test_dir_teardown),
    cmocka_unit_test_setup_teardown(writer_hashes_as_it_writes, tp_test_dir_setup, tp_test_dir_teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
