/* libFuzzer harness over the REST API's pure parsers: the first byte picks one, the rest is its
 * input (split at the first NUL where a parser takes two strings). Each must not crash, leak or
 * read out of bounds, and its answer must hold what its header promises:
 *   - http_route_match against every pattern of the route table: a match has non-empty values
 *     without '/', and putting them back into the pattern gives the path; no match leaves the
 *     path as it was;
 *   - http_range_parse: one range lies inside the representation, first <= last;
 *   - http_etag_match / http_if_range_ok: any header is judged without harm, and a strong tag
 *     always matches itself (and "*"), a weak one never satisfies If-Range;
 *   - http_date_parse: a parsed date formats (http_date_format) to an IMF-fixdate that parses
 *     back to the same time; any time of years 0-9999 formats and parses back;
 *   - the query values of GET /studies (api_studies_glob, _like, _dates, _int): results within
 *     their buffers and ranges, and a value without wildcards matches itself through SQLite's
 *     own GLOB and LIKE ... ESCAPE '\' with the patterns made of it;
 *   - a POST .../jobs body through cJSON and the validation api_jobs_post applies (the body's
 *     fields, a known profile, jobspec_check_params): params that pass have a canonical text
 *     (jobspec_params_canon) that parses, passes again and is its own canonical text;
 *   - uid_check and auth_bearer_parse: a valid UID is 1-64 digits and dots; a parsed token lies
 *     inside the header and is token68.
 * Built and run by tests/fuzz/run.sh. */
#include "api_studies.h"
#include "auth.h"
#include "http.h"
#include "jobspec.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <sqlite3.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define CHECK(c)                                                                       \
  do {                                                                                 \
    if (!(c)) {                                                                        \
      fprintf(stderr, "fuzz_http: %s:%d: check failed: %s\n", __FILE__, __LINE__, #c); \
      abort();                                                                         \
    }                                                                                  \
  } while (0)

static void fuzz_route(const char *path)
{
  size_t n = strlen(path);
  char *buf = malloc(n + 1);
  char *back = malloc(2 * n + 256);
  for (size_t i = 0; http_route_pattern(i); i++) {
    const char *pat = http_route_pattern(i);
    memcpy(buf, path, n + 1);
    struct http_params p;
    memset(&p, 0, sizeof p);
    if (!http_route_match(pat, buf, &p)) {
      CHECK(memcmp(buf, path, n + 1) == 0);
      continue;
    }
    CHECK(p.n >= 0 && p.n <= HTTP_MAX_PARAMS);
    /* the pattern with its values put back is the path */
    size_t k = 0;
    int j = 0;
    for (const char *a = pat; *a;) {
      if (*a == '{') {
        CHECK(j < p.n);
        CHECK(p.name[j] == a + 1);
        const char *v = p.value[j++];
        CHECK(*v && !strchr(v, '/'));
        CHECK(v >= buf && v < buf + n);
        size_t vl = strlen(v);
        memcpy(back + k, v, vl);
        k += vl;
        a = strchr(a, '}') + 1;
      } else {
        back[k++] = *a++;
      }
    }
    back[k] = 0;
    CHECK(j == p.n);
    CHECK(k == n && memcmp(back, path, n) == 0);
  }
  free(buf);
  free(back);
}

static int64_t size_of(const char *s)
{
  int64_t v = 0;
  for (; *s >= '0' && *s <= '9'; s++) v = v > (INT64_MAX - 9) / 10 ? INT64_MAX : v * 10 + (*s - '0');
  return v;
}

static void fuzz_range(const char *hdr, const char *size_text)
{
  int64_t size = size_of(size_text);
  int64_t a = -7, b = -7;
  enum http_range r = http_range_parse(hdr, size, &a, &b);
  CHECK(r == HTTP_RANGE_NONE || r == HTTP_RANGE_ONE || r == HTTP_RANGE_UNSAT);
  if (r == HTTP_RANGE_ONE) CHECK(0 <= a && a <= b && b < size);
  CHECK(http_range_parse(NULL, size, &a, &b) == HTTP_RANGE_NONE);
}

/* A strong entity tag made of s's bytes that may stand inside quotes ("..." 40 at most). */
static void tag_of(const char *s, char *out, size_t n)
{
  size_t k = 0;
  out[k++] = '"';
  for (; *s && k + 2 < n && k < 40; s++)
    if ((unsigned char)*s > 0x20 && *s != '"' && (unsigned char)*s != 0x7f) out[k++] = *s;
  out[k++] = '"';
  out[k] = 0;
}

static void fuzz_etag(const char *hdr, const char *other)
{
  char etag[48];
  tag_of(other, etag, sizeof etag);
  int m = http_etag_match(hdr, etag);
  CHECK(m == 0 || m == 1);
  CHECK(http_etag_match(etag, etag) == 1);
  CHECK(http_etag_match("*", etag) == 1);
  char weak[56];
  snprintf(weak, sizeof weak, "W/%s", etag);
  CHECK(http_etag_match(weak, etag) == 1);  /* If-None-Match compares weakly */
  time_t t = (time_t)(size_of(other) % 253402300800LL);
  int ok = http_if_range_ok(hdr, etag, t);
  CHECK(ok == 0 || ok == 1);
  CHECK(http_if_range_ok(etag, etag, t) == 1);
  CHECK(http_if_range_ok(weak, etag, t) == 0);   /* If-Range compares strongly */
  CHECK(http_if_range_ok(NULL, etag, t) == 1);
  char date[32];
  http_date_format(t, date, sizeof date);
  CHECK(http_if_range_ok(date, etag, t) == 1);
}

static void fuzz_date(const char *s, const uint8_t *raw, size_t n)
{
  time_t t;
  char buf[64];
  if (http_date_parse(s, &t) == 0) {
    struct tm tm;
    if (gmtime_r(&t, &tm) && tm.tm_year + 1900 >= 0 && tm.tm_year + 1900 <= 9999) {
      http_date_format(t, buf, sizeof buf);
      time_t u;
      CHECK(http_date_parse(buf, &u) == 0);
      CHECK(u == t);
    }
  }
  /* any time of years 0..9999 goes round */
  uint64_t x = 0;
  for (size_t i = 0; i < n && i < 8; i++) x = x << 8 | raw[i];
  time_t v = (time_t)(x % (253402300800ULL + 62167219200ULL)) - (time_t)62167219200LL;
  http_date_format(v, buf, sizeof buf);
  CHECK(strlen(buf) == 29);
  time_t w;
  CHECK(http_date_parse(buf, &w) == 0);
  CHECK(w == v);
}

static sqlite3 *db;

static int sql_match(const char *op, const char *value, const char *pattern)
{
  char sql[64];
  snprintf(sql, sizeof sql, "SELECT ?1 %s ?2%s", op, strcmp(op, "LIKE") == 0 ? " ESCAPE '\\'" : "");
  sqlite3_stmt *st = NULL;
  CHECK(sqlite3_prepare_v2(db, sql, -1, &st, NULL) == SQLITE_OK);
  sqlite3_bind_text(st, 1, value, -1, SQLITE_STATIC);
  sqlite3_bind_text(st, 2, pattern, -1, SQLITE_STATIC);
  CHECK(sqlite3_step(st) == SQLITE_ROW);
  int r = sqlite3_column_int(st, 0);
  sqlite3_finalize(st);
  return r;
}

static void fuzz_query(const char *v, const char *other)
{
  size_t cap = 1 + size_of(other) % 600;
  char *out = malloc(cap);
  int wild = strchr(v, '*') || strchr(v, '?');
  for (int like = 0; like < 2; like++) {
    memset(out, 'x', cap);
    int rc = like ? api_studies_like(v, out, cap) : api_studies_glob(v, out, cap);
    CHECK(rc == 0 || rc == 1 || rc == TP_ERANGE || rc == TP_EINVAL);
    if (rc == 0) {
      CHECK(memchr(out, 0, cap) != NULL);
      /* a value without wildcards (and that SQLite reads as the same text) matches itself */
      if (!wild && !like) CHECK(sql_match("GLOB", v, out) == 1);
      if (!wild && like) CHECK(sql_match("LIKE", v, out) == 1);
    }
  }
  free(out);
  char from[9], to[9];
  int rc = api_studies_dates(v, from, to);
  CHECK(rc == 0 || rc == 1 || rc == TP_EINVAL);
  if (rc == 0) {
    CHECK(strlen(from) == 0 || strlen(from) == 8);
    CHECK(strlen(to) == 0 || strlen(to) == 8);
    CHECK(from[0] || to[0]);
    if (from[0] && to[0]) CHECK(strcmp(from, to) <= 0);
  }
  long lo = (long)(size_of(other) % 1000), hi = lo + 100000, x = -1;
  if (api_studies_int(v, lo, hi, &x) == 0) CHECK(x >= lo && x <= hi);
}

/* The checks api_jobs_post applies to a body, in its order; 0 with *params (borrowed) if it
 * would queue a job. */
static int job_body_ok(const cJSON *body, const char **profile, const cJSON **params)
{
  if (!cJSON_IsObject(body)) return -1;
  for (const cJSON *it = body->child; it; it = it->next)
    if (strcmp(it->string, "profile") != 0 && strcmp(it->string, "params") != 0) return -1;
  const cJSON *jp = cJSON_GetObjectItemCaseSensitive(body, "profile");
  if (!cJSON_IsString(jp) || !jobspec_profile_known(jp->valuestring)) return -1;
  *profile = jp->valuestring;
  const cJSON *p = cJSON_GetObjectItemCaseSensitive(body, "params");
  if (p && cJSON_IsNull(p)) p = NULL;
  if (p && !cJSON_IsObject(p)) return -1;
  char err[512];
  err[0] = 0;
  int rc = jobspec_check_params(*profile, p, err, sizeof err);
  CHECK(rc == 0 || rc == TP_EJOB || rc == TP_EPROFILE);
  if (rc) {
    CHECK(err[0]);  /* a refusal names its field */
    return -1;
  }
  *params = p;
  return 0;
}

static void fuzz_job(const char *text, size_t n)
{
  cJSON *body = cJSON_ParseWithLength(text, n);
  const char *profile = NULL;
  const cJSON *params = NULL;
  if (body && job_body_ok(body, &profile, &params) == 0) {
    char *canon = jobspec_params_canon(params);
    CHECK(canon);
    cJSON *again = cJSON_Parse(canon);
    CHECK(again && cJSON_IsObject(again));
    char err[512];
    CHECK(jobspec_check_params(profile, again, err, sizeof err) == 0);
    char *canon2 = jobspec_params_canon(again);
    CHECK(canon2 && strcmp(canon, canon2) == 0);
    free(canon2);
    cJSON_Delete(again);
    free(canon);
  }
  cJSON_Delete(body);
}

static void fuzz_tokens(const char *s)
{
  if (uid_check(s) == 0) {
    size_t n = strlen(s);
    CHECK(n >= 1 && n <= UID_MAX_LEN && uid_valid(s));
    CHECK(strspn(s, "0123456789.") == n && s[0] != '.' && s[n - 1] != '.' && !strstr(s, ".."));
  } else {
    CHECK(!uid_valid(s));
  }
  const char *tok = NULL;
  size_t len = 0;
  if (auth_bearer_parse(s, &tok, &len) == 0) {
    size_t n = strlen(s);
    CHECK(tok >= s && len >= 1 && tok + len <= s + n);
    size_t k = strspn(tok, "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._~+/-");
    CHECK(k >= 1 && k <= len && strspn(tok + k, "=") == len - k);
  }
}

int LLVMFuzzerInitialize(int *argc, char ***argv)
{
  (void)argc;
  (void)argv;
  CHECK(sqlite3_open(":memory:", &db) == SQLITE_OK);
  return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
  if (size < 1) return 0;
  unsigned sel = data[0];
  data++;
  size--;
  char *s = malloc(size + 1);
  memcpy(s, data, size);
  s[size] = 0;
  const char *nul = memchr(s, 0, size);
  const char *other = nul ? nul + 1 : "";
  switch (sel % 8) {
  case 0: fuzz_route(s); break;
  case 1: fuzz_range(s, other); break;
  case 2: fuzz_etag(s, other); break;
  case 3: fuzz_date(s, data, size); break;
  case 4: fuzz_query(s, other); break;
  case 5: fuzz_job(s, size); break;
  case 6: fuzz_tokens(s); break;
  default: fuzz_route(s); fuzz_tokens(s); break;
  }
  free(s);
  return 0;
}
