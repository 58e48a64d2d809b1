/* api_studies: the study list and one study (see api_studies.h). Query values are translated
 * from DICOM matching into GLOB / LIKE patterns here and handed to the index as bound
 * parameters (idx_query_studies), never pasted into SQL; the index picks one prepared statement
 * per combination of filters.
 *
 * DESIGN: the study list is the API's busiest route (a workstation's worklist polls it) and its
 * answer changes only when the index does. Its JSON text is kept in a small cache (CACHE_N
 * entries, least recently used replaced) keyed by the translated query and tagged with the
 * index's generation (idx_generation) read before the query ran: an entry serves a request only
 * while the generation is unchanged, so an answer is never older than the last write committed
 * before the request (a push invalidates every entry at once). A backend without generations
 * is never cached. */
#include "api_studies.h"

#include "api_jobs.h"
#include "idx.h"
#include "tp_err.h"
#include "uid.h"

#include <cjson/cJSON.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LIST_DEFAULT 100
#define LIST_MAX 1000
#define PATTERN_MAX 256   /* bytes of one translated match value */
#define CACHE_N 32        /* study-list answers kept */
#define CACHE_MAX_BYTES (512 * 1024)  /* larger answers are not kept */
#define KEY_MAX (5 * PATTERN_MAX + 96)

struct cache_entry {
  const struct idx *ix;   /* the index it was computed on (compared, not used) */
  char key[KEY_MAX];
  uint64_t gen;
  char *text;             /* owned */
  size_t len;
  uint64_t used;          /* LRU clock */
};

static struct {
  pthread_mutex_t mu;
  struct cache_entry e[CACHE_N];
  uint64_t clock;
} cache = {PTHREAD_MUTEX_INITIALIZER, {{0}}, 0};

/* A copy of the cached answer of (ix, key) at gen: 0 with *text (malloc'ed) and *len, or -1. */
static int cache_get(const struct idx *ix, const char *key, uint64_t gen, char **text, size_t *len)
{
  int rc = -1;
  pthread_mutex_lock(&cache.mu);
  for (int i = 0; i < CACHE_N; i++) {
    struct cache_entry *c = &cache.e[i];
    if (!c->text || c->ix != ix || c->gen != gen || strcmp(c->key, key) != 0) continue;
    if ((*text = malloc(c->len + 1))) {
      memcpy(*text, c->text, c->len + 1);
      *len = c->len;
      c->used = ++cache.clock;
      rc = 0;
    }
    break;
  }
  pthread_mutex_unlock(&cache.mu);
  return rc;
}

/* Keeps a copy of text as the answer of (ix, key) at gen (out of memory: not kept). */
static void cache_put(const struct idx *ix, const char *key, uint64_t gen, const char *text, size_t len)
{
  if (len > CACHE_MAX_BYTES || strlen(key) >= KEY_MAX) return;
  char *copy = malloc(len + 1);
  if (!copy) return;
  memcpy(copy, text, len + 1);
  pthread_mutex_lock(&cache.mu);
  struct cache_entry *v = &cache.e[0];
  for (int i = 0; i < CACHE_N; i++) {
    struct cache_entry *c = &cache.e[i];
    if (c->text && c->ix == ix && strcmp(c->key, key) == 0) { v = c; break; }  /* the same query: replaced */
    if (!c->text || (c->ix == ix && c->gen != gen)) { v = c; break; }         /* free, or stale */
    if (c->used < v->used) v = c;
  }
  free(v->text);
  v->ix = ix;
  snprintf(v->key, sizeof v->key, "%s", key);
  v->gen = gen;
  v->text = copy;
  v->len = len;
  v->used = ++cache.clock;
  pthread_mutex_unlock(&cache.mu);
}

/* ---- pure helpers ---- */

/* 1 if v is empty or only '*' (universal match), -1 for a control character, else 0. */
static int universal(const char *v)
{
  int only_star = 1;
  for (const unsigned char *p = (const unsigned char *)v; *p; p++) {
    if (*p < 0x20 || *p == 0x7f) return -1;
    if (*p != '*') only_star = 0;
  }
  return only_star;
}

static int put(char *out, size_t n, size_t *k, const char *s)
{
  size_t l = strlen(s);
  if (*k + l + 1 > n) return TP_ERANGE;
  memcpy(out + *k, s, l);
  *k += l;
  out[*k] = 0;
  return 0;
}

/* v rewritten character by character into out: map(c) for c, or c itself where map gives NULL.
 * 1 for a universal match (out untouched), TP_EINVAL, TP_ERANGE, or 0. */
static int rewrite(const char *v, char *out, size_t n, const char *(*map)(char c))
{
  int u = universal(v);
  if (u < 0) return TP_EINVAL;
  if (u) return 1;
  size_t k = 0;
  if (n) out[0] = 0;
  for (const char *p = v; *p; p++) {
    char one[2] = {*p, 0};
    const char *t = map(*p);
    int rc = put(out, n, &k, t ? t : one);
    if (rc) return rc;
  }
  return 0;
}

static const char *glob_char(char c) { return c == '[' ? "[[]" : NULL; }

static const char *like_char(char c)
{
  return c == '*' ? "%" : c == '?' ? "_" : c == '%' ? "\\%" : c == '_' ? "\\_" : c == '\\' ? "\\\\" : NULL;
}

int api_studies_glob(const char *v, char *out, size_t n) { return rewrite(v, out, n, glob_char); }

int api_studies_like(const char *v, char *out, size_t n) { return rewrite(v, out, n, like_char); }

/* 8 digits at s forming a calendar date (Gregorian, leap years). */
static int date_ok(const char *s)
{
  for (int i = 0; i < 8; i++)
    if (s[i] < '0' || s[i] > '9') return 0;
  int y = (s[0] - '0') * 1000 + (s[1] - '0') * 100 + (s[2] - '0') * 10 + (s[3] - '0');
  int m = (s[4] - '0') * 10 + (s[5] - '0');
  int d = (s[6] - '0') * 10 + (s[7] - '0');
  static const int mdays[12] = {31, 29, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
  if (m < 1 || m > 12 || d < 1 || d > mdays[m - 1]) return 0;
  if (m == 2 && d == 29 && !((y % 4 == 0 && y % 100 != 0) || y % 400 == 0)) return 0;
  return 1;
}

int api_studies_dates(const char *v, char from[9], char to[9])
{
  from[0] = to[0] = 0;
  if (!*v) return 1;
  size_t n = strlen(v);
  const char *dash = strchr(v, '-');
  if (!dash) {
    if (n != 8 || !date_ok(v)) return TP_EINVAL;
    memcpy(from, v, 8), from[8] = 0;
    memcpy(to, v, 8), to[8] = 0;
    return 0;
  }
  size_t a = (size_t)(dash - v), b = n - a - 1;
  if ((a != 0 && a != 8) || (b != 0 && b != 8) || (a == 0 && b == 0)) return TP_EINVAL;
  if (a && !date_ok(v)) return TP_EINVAL;
  if (b && !date_ok(dash + 1)) return TP_EINVAL;
  if (a) memcpy(from, v, 8), from[8] = 0;
  if (b) memcpy(to, dash + 1, 8), to[8] = 0;
  if (a && b && strcmp(from, to) > 0) return TP_EINVAL;
  return 0;
}

int api_studies_int(const char *v, long lo, long hi, long *out)
{
  if (!v || !*v || strlen(v) > 12) return TP_EINVAL;
  long x = 0;
  for (const char *p = v; *p; p++) {
    if (*p < '0' || *p > '9') return TP_EINVAL;
    x = x * 10 + (*p - '0');
  }
  if (x < lo || x > hi) return TP_EINVAL;
  *out = x;
  return 0;
}

/* ---- shared ---- */

struct known_check { const char *const *known; const char *bad; };

static int check_key(void *arg, const char *key, const char *value)
{
  (void)value;
  struct known_check *k = arg;
  for (const char *const *p = k->known; *p; p++)
    if (strcmp(*p, key) == 0) return 0;
  k->bad = key;
  return 1;
}

int api_studies_known(const struct http_req *req, struct http_resp *resp, const char *const *known)
{
  struct known_check k = {known, NULL};
  if (!http_query_each(req, check_key, &k)) return 0;
  char list[256] = "";
  for (const char *const *p = known; *p; p++) {
    if (list[0]) strncat(list, ", ", sizeof list - strlen(list) - 1);
    strncat(list, *p, sizeof list - strlen(list) - 1);
  }
  http_errorf(resp, 400, "unknown_parameter", "%.64s: unknown query parameter (known: %s)", k.bad, list);
  return -1;
}

int api_studies_page(const struct http_req *req, struct http_resp *resp, long def, long max, long *limit,
                     long *offset)
{
  const char *l = http_query(req, "limit"), *o = http_query(req, "offset");
  *limit = def;
  *offset = 0;
  if (l && api_studies_int(l, 1, max, limit))
    return http_errorf(resp, 400, "invalid_query", "limit: an integer from 1 to %ld", max), -1;
  if (o && api_studies_int(o, 0, 1000000000L, offset))
    return http_errorf(resp, 400, "invalid_query", "offset: an integer from 0 to 1000000000"), -1;
  return 0;
}

/* "A\B" as a JSON array of strings ([] for ""). */
static cJSON *multi(const char *v)
{
  cJSON *a = cJSON_CreateArray();
  if (!a) return NULL;
  while (*v) {
    const char *e = strchr(v, '\\');
    size_t n = e ? (size_t)(e - v) : strlen(v);
    char buf[128];
    snprintf(buf, sizeof buf, "%.*s", (int)(n < sizeof buf ? n : sizeof buf - 1), v);
    cJSON_AddItemToArray(a, cJSON_CreateString(buf));
    v += n;
    if (*v) v++;
  }
  return a;
}

/* Keys added as constants (cJSON_AddItemToObjectCS: not copied, not freed): the uncached study
 * list builds 100 of these objects per request, and each copied key was an allocation. */
static void add_str(cJSON *o, const char *key, const char *v) { cJSON_AddItemToObjectCS(o, key, cJSON_CreateString(v)); }
static void add_num(cJSON *o, const char *key, double v) { cJSON_AddItemToObjectCS(o, key, cJSON_CreateNumber(v)); }

static cJSON *study_json(const struct idx_study *s)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  char url[128];
  add_str(o, "StudyInstanceUID", s->study_uid);
  add_str(o, "PatientID", s->patient_id);
  add_str(o, "PatientName", s->patient_name);
  add_str(o, "StudyDate", s->study_date);
  add_str(o, "StudyDescription", s->study_description);
  add_str(o, "AccessionNumber", s->accession_number);
  cJSON_AddItemToObjectCS(o, "ModalitiesInStudy", multi(s->modalities));
  add_num(o, "NumberOfStudyRelatedSeries", (double)s->n_series);
  add_num(o, "NumberOfStudyRelatedInstances", (double)s->n_instances);
  memcpy(url, "/api/v1/studies/", 16);
  memcpy(url + 16, s->study_uid, strlen(s->study_uid) + 1);  /* a UID: at most 64 characters */
  add_str(o, "url", url);
  return o;
}

cJSON *api_studies_series_json(const struct idx_series *s)
{
  cJSON *o = cJSON_CreateObject();
  if (!o) return NULL;
  char buf[128];
  cJSON_AddStringToObject(o, "SeriesInstanceUID", s->series_uid);
  cJSON_AddStringToObject(o, "StudyInstanceUID", s->study_uid);
  cJSON_AddStringToObject(o, "Modality", s->modality);
  cJSON_AddStringToObject(o, "SeriesDescription", s->description);
  if (s->has_number) cJSON_AddNumberToObject(o, "SeriesNumber", (double)s->number);
  else cJSON_AddNullToObject(o, "SeriesNumber");
  cJSON_AddNumberToObject(o, "NumberOfSeriesRelatedInstances", (double)s->instances);
  cJSON_AddStringToObject(o, "state", s->stable ? "stable" : "receiving");
  api_jobs_time(s->last_instance_at, buf, sizeof buf);
  cJSON_AddStringToObject(o, "last_instance_at", buf);
  snprintf(buf, sizeof buf, "/api/v1/series/%s", s->series_uid);
  cJSON_AddStringToObject(o, "url", buf);
  return o;
}

/* ---- handlers ---- */

static int add_study(void *arg, const struct idx_study *s)
{
  cJSON *o = study_json(s);
  if (!o) return TP_ENOMEM;
  cJSON_AddItemToArray(arg, o);
  return 0;
}

/* One match parameter: translated into buf (*pat = buf, or NULL for no filter); -1 with resp set. */
static int match_param(const struct http_req *req, struct http_resp *resp, const char *key, int like, char *buf,
                       size_t n, const char **pat)
{
  *pat = NULL;
  const char *v = http_query(req, key);
  if (!v) return 0;
  int rc = like ? api_studies_like(v, buf, n) : api_studies_glob(v, buf, n);
  if (rc == 1) return 0;
  if (rc == TP_ERANGE) return http_errorf(resp, 400, "invalid_query", "%s: the value is too long", key), -1;
  if (rc) return http_errorf(resp, 400, "invalid_query", "%s: control characters are not allowed", key), -1;
  *pat = buf;
  return 0;
}

int api_studies_list(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {"PatientID", "PatientName", "StudyDate", "Modality", "AccessionNumber",
                                      "limit", "offset", NULL};
  if (api_studies_known(req, resp, known)) return 0;
  struct idx_study_query q;
  memset(&q, 0, sizeof q);
  char pid[PATTERN_MAX], pname[PATTERN_MAX], acc[PATTERN_MAX], mod[PATTERN_MAX], from[9], to[9];
  if (match_param(req, resp, "PatientID", 0, pid, sizeof pid, &q.patient_id_glob) ||
      match_param(req, resp, "PatientName", 1, pname, sizeof pname, &q.patient_name_like) ||
      match_param(req, resp, "AccessionNumber", 0, acc, sizeof acc, &q.accession_glob) ||
      match_param(req, resp, "Modality", 0, mod, sizeof mod, &q.modality_glob))
    return 0;
  const char *d = http_query(req, "StudyDate");
  if (d) {
    int rc = api_studies_dates(d, from, to);
    if (rc < 0)
      return http_errorf(resp, 400, "invalid_query",
                         "StudyDate: YYYYMMDD, YYYYMMDD-YYYYMMDD, -YYYYMMDD or YYYYMMDD- (real dates, start <= end)");
    if (rc == 0) {
      q.date_from = from[0] ? from : NULL;
      q.date_to = to[0] ? to : NULL;
    }
  }
  if (api_studies_page(req, resp, LIST_DEFAULT, LIST_MAX, &q.limit, &q.offset)) return 0;

  /* the key: every translated value (none holds a control character) and the page */
  char key[KEY_MAX], *text = NULL;
  size_t len = 0;
  uint64_t gen = 0;
  int cacheable = idx_generation(req->ctx->idx, &gen) == 0;
  snprintf(key, sizeof key, "%s\x1f%s\x1f%s\x1f%s\x1f%s\x1f%s\x1f%ld\x1f%ld", q.patient_id_glob ? q.patient_id_glob : "\x1e",
           q.patient_name_like ? q.patient_name_like : "\x1e", q.accession_glob ? q.accession_glob : "\x1e",
           q.modality_glob ? q.modality_glob : "\x1e", q.date_from ? q.date_from : "", q.date_to ? q.date_to : "",
           q.limit, q.offset);
  if (cacheable && cache_get(req->ctx->idx, key, gen, &text, &len) == 0)
    return http_text(resp, 200, "application/json", text, len);

  cJSON *o = cJSON_CreateObject();
  cJSON *arr = o ? cJSON_AddArrayToObject(o, "studies") : NULL;
  if (!arr) {
    cJSON_Delete(o);
    return http_error(resp, 500, "out of memory");
  }
  int64_t total = 0;
  int rc = idx_query_studies(req->ctx->idx, &q, add_study, arr, &total);
  if (rc) {
    cJSON_Delete(o);
    if (rc == TP_ENOMEM) return http_error(resp, 500, "out of memory");
    return api_jobs_store_error(resp, rc, "study");
  }
  cJSON_AddNumberToObject(o, "total", (double)total);
  cJSON_AddNumberToObject(o, "limit", (double)q.limit);
  cJSON_AddNumberToObject(o, "offset", (double)q.offset);
  cJSON_AddBoolToObject(o, "more", q.offset + cJSON_GetArraySize(arr) < total);
  if (!cacheable) return http_json(resp, 200, o);
  text = cJSON_PrintUnformatted(o);
  cJSON_Delete(o);
  if (!text) return http_error(resp, 500, "out of memory");
  len = strlen(text);
  cache_put(req->ctx->idx, key, gen, text, len);
  return http_text(resp, 200, "application/json", text, len);
}

/* The path's {uid} as a study: 0 and *s, or -1 with resp set (400, 404, 503). */
static int study_of(const struct http_req *req, struct http_resp *resp, struct idx_study *s)
{
  const char *uid = http_param(req, "uid");
  if (uid_check(uid) != 0)
    return http_errorf(resp, 400, "invalid_uid", "malformed Study Instance UID: %s", uid_reason(uid)), -1;
  int rc = idx_study_get(req->ctx->idx, uid, s);
  if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_study", "no such study"), -1;
  if (rc) return api_jobs_store_error(resp, rc, "study"), -1;
  return 0;
}

int api_studies_get(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {NULL};
  struct idx_study s;
  if (study_of(req, resp, &s) || api_studies_known(req, resp, known)) return 0;
  return http_json(resp, 200, study_json(&s));
}

static int add_series(void *arg, const struct idx_series *s)
{
  cJSON *o = api_studies_series_json(s);
  if (!o) return TP_ENOMEM;
  cJSON_AddItemToArray(arg, o);
  return 0;
}

int api_studies_series(const struct http_req *req, struct http_resp *resp)
{
  static const char *const known[] = {NULL};
  struct idx_study s;
  if (study_of(req, resp, &s) || api_studies_known(req, resp, known)) return 0;
  cJSON *o = cJSON_CreateObject();
  cJSON *arr = o ? cJSON_AddArrayToObject(o, "series") : NULL;
  if (!arr) {
    cJSON_Delete(o);
    return http_error(resp, 500, "out of memory");
  }
  cJSON_AddStringToObject(o, "StudyInstanceUID", s.study_uid);
  int rc = idx_study_series(req->ctx->idx, s.study_uid, add_series, arr);
  if (rc) {
    cJSON_Delete(o);
    if (rc == TP_ENOMEM) return http_error(resp, 500, "out of memory");
    if (rc == TP_ENOENT) return http_errorf(resp, 404, "unknown_study", "no such study");
    return api_jobs_store_error(resp, rc, "series");
  }
  return http_json(resp, 200, o);
}
