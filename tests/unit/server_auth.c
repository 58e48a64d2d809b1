/* Unit tests for the REST API's bearer tokens (server/auth.c) on a real index database: the
 * SHA-256 hex against the FIPS 180-2 vectors; the Authorization header's parsing (the scheme in
 * any case, spaces, token68 padding, a missing, empty or two-word token, another scheme, a
 * control character, a header over AUTH_HEADER_MAX); token creation (the secret's form, only
 * its hash in the table, default and duplicate names, bad roles and names), list and revoke (by
 * name and id, twice, unknown); the check (missing, unknown, read on an admin route, admin) and
 * its cache: a token revoked or created by another connection is refused or accepted after the
 * refresh, within a bound, without a reopen; last_used_at written at close. */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <sqlite3.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/time.h>
#include <unistd.h>
#include <cmocka.h>

#include "auth.h"
#include "idx_sqlite.h"
#include "tp_err.h"
#include "tp_test.h"

static char dir[64];
static char dbpath[128];
static char err[512];

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

static void hashing(void **state)
{
  (void)state;
  char h[65];
  auth_hash_hex("abc", 3, h);
  assert_string_equal(h, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  auth_hash_hex("", 0, h);
  assert_string_equal(h, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  const char *two = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";
  auth_hash_hex(two, strlen(two), h);
  assert_string_equal(h, "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

/* the token parse_ok finds in hdr, or NULL when refused */
static const char *parsed(const char *hdr, char *buf, size_t n)
{
  const char *t;
  size_t len;
  if (auth_bearer_parse(hdr, &t, &len) != 0) return NULL;
  snprintf(buf, n, "%.*s", (int)len, t);
  return buf;
}

static void header_parsing(void **state)
{
  (void)state;
  char b[1024];
  assert_string_equal(parsed("Bearer tp_abc-_.~+/", b, sizeof b), "tp_abc-_.~+/");
  assert_string_equal(parsed("bearer abc", b, sizeof b), "abc");   /* the scheme in any case */
  assert_string_equal(parsed("BEARER abc", b, sizeof b), "abc");
  assert_string_equal(parsed("BeArEr abc", b, sizeof b), "abc");
  assert_string_equal(parsed("Bearer    abc  ", b, sizeof b), "abc");
  assert_string_equal(parsed("Bearer\tabc", b, sizeof b), "abc");
  assert_string_equal(parsed("Bearer abc==", b, sizeof b), "abc==");  /* token68 padding */
  assert_null(parsed(NULL, b, sizeof b));
  assert_null(parsed("", b, sizeof b));
  assert_null(parsed("Bearer", b, sizeof b));        /* no token */
  assert_null(parsed("Bearer ", b, sizeof b));       /* empty token */
  assert_null(parsed("Bearer    ", b, sizeof b));
  assert_null(parsed("Bearerabc", b, sizeof b));     /* no space after the scheme */
  assert_null(parsed("Basic YWxhZGRpbjpvcGVu", b, sizeof b));
  assert_null(parsed("Token abc", b, sizeof b));
  assert_null(parsed("Bearer abc def", b, sizeof b));  /* two words */
  assert_null(parsed("Bearer abc,def", b, sizeof b));
  assert_null(parsed("Bearer =abc", b, sizeof b));     /* padding first */
  assert_null(parsed("Bearer abc=d", b, sizeof b));    /* padding inside */
  assert_null(parsed("Bearer ab\x01" "c", b, sizeof b));
  assert_null(parsed("Bearer \"abc\"", b, sizeof b));
  /* over AUTH_HEADER_MAX: refused unparsed; at the limit: parsed */
  char *big = malloc(AUTH_HEADER_MAX + 64);
  strcpy(big, "Bearer ");
  memset(big + 7, 'a', AUTH_HEADER_MAX - 7);
  big[AUTH_HEADER_MAX] = 0;
  char *out = malloc(AUTH_HEADER_MAX + 1);
  assert_non_null(parsed(big, out, AUTH_HEADER_MAX + 1));
  assert_int_equal(strlen(out), AUTH_HEADER_MAX - 7);
  memset(big + 7, 'a', AUTH_HEADER_MAX + 50 - 7);
  big[AUTH_HEADER_MAX + 50] = 0;
  assert_null(parsed(big, out, AUTH_HEADER_MAX + 1));
  free(out);
  free(big);
}

static void roles_and_names(void **state)
{
  (void)state;
  assert_int_equal(auth_role_parse("read"), AUTH_ROLE_READ);
  assert_int_equal(auth_role_parse("admin"), AUTH_ROLE_ADMIN);
  assert_int_equal(auth_role_parse("Admin"), AUTH_ROLE_NONE);
  assert_int_equal(auth_role_parse("write"), AUTH_ROLE_NONE);
  assert_int_equal(auth_role_parse(NULL), AUTH_ROLE_NONE);
  assert_true(auth_name_ok("tour"));
  assert_true(auth_name_ok("ws-7.planning_A"));
  assert_true(auth_name_ok("7a"));
  assert_false(auth_name_ok(""));
  assert_false(auth_name_ok("42"));  /* would read as an id */
  assert_false(auth_name_ok("a b"));
  assert_false(auth_name_ok("a/b"));
  char longname[AUTH_NAME_MAX + 1];
  memset(longname, 'x', AUTH_NAME_MAX);
  longname[AUTH_NAME_MAX] = 0;
  assert_false(auth_name_ok(longname));
  longname[AUTH_NAME_MAX - 1] = 0;
  assert_true(auth_name_ok(longname));
}

static int setup(void **state)
{
  (void)state;
  assert_int_equal(tp_test_mkdtemp(dir, sizeof dir, "auth"), 0);
  snprintf(dbpath, sizeof dbpath, "%s/index.sqlite", dir);
  struct idx *ix = NULL;
  assert_int_equal(idx_sqlite_open(dbpath, &ix, err, sizeof err), 0);  /* the schema */
  idx_close(ix);
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  return tp_test_rmtree(dir);
}

static int count_cb(void *arg, const struct auth_token *t)
{
  (void)t;
  (*(int *)arg)++;
  return 0;
}

static int64_t sql_int(const char *q)
{
  sqlite3 *db;
  sqlite3_stmt *st;
  assert_int_equal(sqlite3_open_v2(dbpath, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
  assert_int_equal(sqlite3_prepare_v2(db, q, -1, &st, NULL), SQLITE_OK);
  assert_int_equal(sqlite3_step(st), SQLITE_ROW);
  int64_t v = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_close(db);
  return v;
}

static void administration(void **state)
{
  (void)state;
  char s1[AUTH_TOKEN_LEN + 1], s2[AUTH_TOKEN_LEN + 1], s3[AUTH_TOKEN_LEN + 1];
  struct auth_token t;
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "ws1", s1, &t, err, sizeof err), 0);
  assert_int_equal(strlen(s1), AUTH_TOKEN_LEN);
  assert_memory_equal(s1, "tp_", 3);
  assert_int_equal(strspn(s1 + 3, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-_"), AUTH_TOKEN_LEN - 3);
  assert_string_equal(t.name, "ws1");
  assert_int_equal(t.role, AUTH_ROLE_READ);
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_ADMIN, NULL, s2, &t, err, sizeof err), 0);
  assert_string_equal(t.name, "token-2");  /* the default name */
  assert_string_not_equal(s1, s2);
  /* only the hash is stored */
  char h[65], q[256];
  auth_hash_hex(s1, strlen(s1), h);
  snprintf(q, sizeof q, "SELECT count(*) FROM tokens WHERE hash = '%s' AND name = 'ws1' AND role = 'read'", h);
  assert_int_equal(sql_int(q), 1);
  snprintf(q, sizeof q, "SELECT count(*) FROM tokens WHERE instr(hash || name || role, '%s') > 0", s1 + 3);
  assert_int_equal(sql_int(q), 0);
  /* refusals */
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "ws1", s3, &t, err, sizeof err), TP_EEXIST);
  assert_non_null(strstr(err, "ws1"));
  assert_string_equal(s3, "");  /* no secret shown for a token that was not made */
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_NONE, "x", s3, &t, err, sizeof err), TP_EINVAL);
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "a b", s3, &t, err, sizeof err), TP_EINVAL);
  assert_int_equal(sql_int("SELECT count(*) FROM tokens"), 2);
  int n = 0;
  assert_int_equal(auth_token_list(dbpath, count_cb, &n, err, sizeof err), 0);
  assert_int_equal(n, 2);
  /* revoke by id, twice, and an unknown one */
  int was = -1;
  assert_int_equal(auth_token_revoke(dbpath, "2", &t, &was, err, sizeof err), 0);
  assert_int_equal(was, 0);
  assert_string_equal(t.name, "token-2");
  assert_true(t.revoked_at > 0);
  double first = t.revoked_at;
  assert_int_equal(auth_token_revoke(dbpath, "token-2", &t, &was, err, sizeof err), 0);
  assert_int_equal(was, 1);
  assert_true(t.revoked_at == first);  /* the first revocation's time kept */
  assert_int_equal(auth_token_revoke(dbpath, "nobody", &t, &was, err, sizeof err), TP_ENOENT);
  assert_int_equal(auth_token_revoke(dbpath, "99", &t, &was, err, sizeof err), TP_ENOENT);
  /* the revoked token's name stays taken */
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "token-2", s3, &t, err, sizeof err), TP_EEXIST);
}

static void check_and_refresh(void **state)
{
  (void)state;
  char rd[AUTH_TOKEN_LEN + 1], ad[AUTH_TOKEN_LEN + 1], late[AUTH_TOKEN_LEN + 1], hdr[128], name[AUTH_NAME_MAX];
  struct auth_token t;
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "reader", rd, &t, err, sizeof err), 0);
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_ADMIN, "boss", ad, &t, err, sizeof err), 0);
  struct auth *a = NULL;
  assert_int_equal(auth_open(dbpath, 50, &a, err, sizeof err), 0);

  assert_int_equal(auth_check(a, NULL, AUTH_ROLE_NONE, name, sizeof name), AUTH_OK);  /* an open route */
  assert_int_equal(auth_check(a, NULL, AUTH_ROLE_READ, name, sizeof name), AUTH_MISSING);
  assert_int_equal(auth_check(a, "Bearer ", AUTH_ROLE_READ, name, sizeof name), AUTH_INVALID);
  assert_int_equal(auth_check(a, "Bearer tp_AAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAAA", AUTH_ROLE_READ, name, sizeof name),
                   AUTH_INVALID);
  snprintf(hdr, sizeof hdr, "Basic %s", rd);
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_INVALID);
  snprintf(hdr, sizeof hdr, "Bearer %.*s", AUTH_TOKEN_LEN - 1, rd);  /* one character short */
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_INVALID);
  snprintf(hdr, sizeof hdr, "bearer %s", rd);
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_OK);
  assert_string_equal(name, "reader");
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_ADMIN, name, sizeof name), AUTH_FORBIDDEN);
  assert_string_equal(name, "reader");
  snprintf(hdr, sizeof hdr, "Bearer %s", ad);
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_ADMIN, name, sizeof name), AUTH_OK);
  assert_string_equal(name, "boss");
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_OK);

  /* revoked by another connection (as `tetrapacsd token revoke` does): refused after the next
   * refresh (50 ms here), well within 1 s, without reopening */
  int was;
  assert_int_equal(auth_token_revoke(dbpath, "reader", &t, &was, err, sizeof err), 0);
  double t0 = now_s();
  snprintf(hdr, sizeof hdr, "Bearer %s", rd);
  while (auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name) == AUTH_OK && now_s() - t0 < 5) usleep(5000);
  double took = now_s() - t0;
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_INVALID);
  assert_string_equal(name, "");
  print_message("revoked token refused after %.3f s (refresh every 0.05 s)\n", took);
  assert_true(took < 1.0);
  /* a token created after the open is accepted after the refresh */
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "late", late, &t, err, sizeof err), 0);
  snprintf(hdr, sizeof hdr, "Bearer %s", late);
  t0 = now_s();
  while (auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name) != AUTH_OK && now_s() - t0 < 5) usleep(5000);
  assert_int_equal(auth_check(a, hdr, AUTH_ROLE_READ, name, sizeof name), AUTH_OK);
  assert_string_equal(name, "late");
  assert_true(now_s() - t0 < 1.0);
  /* the admin token was used, "late" too; last_used_at is written at close, not per request */
  assert_int_equal(sql_int("SELECT count(*) FROM tokens WHERE name = 'boss' AND last_used_at IS NOT NULL"), 0);
  auth_close(a);
  assert_int_equal(sql_int("SELECT count(*) FROM tokens WHERE name IN ('boss', 'late') AND last_used_at > 0"), 2);
  assert_int_equal(sql_int("SELECT count(*) FROM tokens WHERE name = 'reader' AND last_used_at > 0"), 1);
  auth_close(NULL);
}

/* Four request threads check two tokens while the main thread revokes one and creates others
 * (each change a reload and a snapshot swap): the kept token is never refused, the revoked one
 * never accepted once refused. */
struct hammer {
  struct auth *a;
  char keep[80], gone[80];
  int stop;                 /* __atomic: the main thread ends the run */
  long checks, keep_refused, gone_back;
};

static void *hammer_main(void *arg)
{
  struct hammer *h = arg;
  char name[AUTH_NAME_MAX];
  int gone_refused = 0;
  long n = 0, kr = 0, gb = 0;
  while (!__atomic_load_n(&h->stop, __ATOMIC_RELAXED)) {
    if (auth_check(h->a, h->keep, AUTH_ROLE_READ, name, sizeof name) != AUTH_OK) kr++;
    enum auth_verdict v = auth_check(h->a, h->gone, AUTH_ROLE_READ, name, sizeof name);
    if (v == AUTH_OK && gone_refused) gb++;
    if (v != AUTH_OK) gone_refused = 1;
    n += 2;
  }
  __atomic_add_fetch(&h->checks, n, __ATOMIC_RELAXED);
  __atomic_add_fetch(&h->keep_refused, kr, __ATOMIC_RELAXED);
  __atomic_add_fetch(&h->gone_back, gb, __ATOMIC_RELAXED);
  return NULL;
}

static void concurrent_checks(void **state)
{
  (void)state;
  char keep[AUTH_TOKEN_LEN + 1], gone[AUTH_TOKEN_LEN + 1], other[AUTH_TOKEN_LEN + 1];
  struct auth_token t;
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_ADMIN, "keep", keep, &t, err, sizeof err), 0);
  assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, "gone", gone, &t, err, sizeof err), 0);
  static struct hammer h;
  memset(&h, 0, sizeof h);
  assert_int_equal(auth_open(dbpath, 20, &h.a, err, sizeof err), 0);
  snprintf(h.keep, sizeof h.keep, "Bearer %s", keep);
  snprintf(h.gone, sizeof h.gone, "Bearer %s", gone);
  pthread_t th[4];
  for (int i = 0; i < 4; i++) assert_int_equal(pthread_create(&th[i], NULL, hammer_main, &h), 0);
  double t0 = now_s();
  char nm[32];
  for (int i = 0; i < 5; i++) {  /* five reloads while the threads check */
    snprintf(nm, sizeof nm, "other-%d", i);
    assert_int_equal(auth_token_create(dbpath, AUTH_ROLE_READ, nm, other, &t, err, sizeof err), 0);
    usleep(60000);
  }
  int was;
  assert_int_equal(auth_token_revoke(dbpath, "gone", &t, &was, err, sizeof err), 0);
  usleep(200000);
  __atomic_store_n(&h.stop, 1, __ATOMIC_RELAXED);
  for (int i = 0; i < 4; i++) pthread_join(th[i], NULL);
  double took = now_s() - t0;
  char name[AUTH_NAME_MAX];
  assert_int_equal(auth_check(h.a, h.gone, AUTH_ROLE_READ, name, sizeof name), AUTH_INVALID);
  assert_int_equal(h.keep_refused, 0);
  assert_int_equal(h.gone_back, 0);
  assert_true(h.checks > 1000);
  print_message("%ld checks on 4 threads in %.2f s across 6 reloads (%.0f checks/s)\n", h.checks, took,
                h.checks / took);
  auth_close(h.a);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(hashing),
    cmocka_unit_test(header_parsing),
    cmocka_unit_test(roles_and_names),
    cmocka_unit_test_setup_teardown(administration, setup, teardown),
    cmocka_unit_test_setup_teardown(check_and_refresh, setup, teardown),
    cmocka_unit_test_setup_teardown(concurrent_checks, setup, teardown),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
