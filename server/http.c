/* http: libmicrohttpd daemon, the route table and the request's life (see http.h). The daemon
 * runs its own polling thread and a small thread pool; handlers run on those threads, never on
 * the libuv loop.
 *
 * DESIGN: one struct request per HTTP request, created at MHD's first call for it (headers
 * only), which matches the route and refuses an announced body over HTTP_BODY_MAX at once
 * (413 before reading it); later calls append the body (a chunked body that grows too large is
 * read and dropped, answered 413 at its end); the last call runs the handler and queues the
 * answer. The request-completed callback writes the access-log row and frees the request with
 * everything it owns (path copy, body, parsed JSON, handler answer, MHD response).
 *
 * Files are opened below DATA/results or DATA/dicom one component at a time with O_NOFOLLOW
 * from a descriptor of the data directory taken at start. A body over HTTP_CONN_MEMORY sent over
 * plain HTTP (200 or 206, not HEAD) goes out from a read-only shared mapping of the part sent
 * (map_body), handed to MHD as a buffer that MHD sends with send(2) in writes as large as the
 * socket takes: no copy in this process, no heap (the page cache holds the bytes; the mapping
 * ends with the response). Larger than the connection's memory pool, the body cannot be copied
 * into MHD's write buffer: MHD only passes the pointer to the kernel.
 * Not sendfile, which libmicrohttpd 0.9.75 uses for a descriptor (128 KiB a poll turn): the
 * client reading sendfile's page-cache segments spends about 1.5x the CPU per answer that it
 * spends on send()'s, so on a machine the client shares the download was slower than Orthanc's
 * send() from memory although this side spent less (docs/benchmarks.md, bench-api). The
 * stored files are never truncated in place (written under a temporary name, renamed; a
 * replacement takes the other name): should one be truncated by hand, only the kernel reads
 * the mapping (send's copy), which then fails with EFAULT and MHD closes that connection, as a
 * short sendfile would; no SIGBUS. Under TLS GnuTLS would read the mapping in this process, so
 * there MHD gets the descriptor (it reads it into its buffer and encrypts, tested by
 * api_tls.sh), as it does for a 304 and HEAD, which carry no body, or when the mapping fails.
 * The descriptor (or the mapping) belongs to the MHD response from then on.
 *
 * HTTPS is MHD's own (GnuTLS): the PEM files are read once at start and checked with libcrypto
 * (which the server links already) so that a wrong file is named, not just "TLS failed"; the
 * text stays in struct http while the daemon runs. The request-completed callback also feeds
 * the metrics (metrics.h) with the route's pattern, the status and the latency. */
#include "http.h"

#include "alog.h"
#include "auth.h"
#include "api_health.h"
#include "api_instances.h"
#include "api_jobs.h"
#include "api_metrics.h"
#include "api_report.h"
#include "api_results.h"
#include "api_schedule.h"
#include "api_series.h"
#include "api_studies.h"
#include "api_viewer.h"
#include "jobq.h"
#include "log.h"
#include "metrics.h"
#include "tp_err.h"

#include <arpa/inet.h>
#include <cjson/cJSON.h>
#include <ctype.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <microhttpd.h>
#include <openssl/bio.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <unistd.h>

struct route {
  const char *method;
  const char *pattern;
  http_handler handler;
  const char *log;       /* access-log route name (NULL: the pattern after /api/v1/); the
                          * scheduler counts "mask" and "mesh" as calls */
  enum http_role role;   /* who may call it (cfg http_auth / metrics_auth; server/auth.h) */
};

/* The REST API grows here: one line per {method, path}, one file per resource. */
static const struct route routes[] = {
  {"GET", "/api/v1/health", api_health_get, "health", HTTP_ROLE_OPEN},
  {"POST", "/api/v1/series/{uid}/jobs", api_jobs_post, "jobs", HTTP_ROLE_ADMIN},
  {"GET", "/api/v1/series/{uid}/results", api_results_get, "results", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}/mask", api_results_mask, "mask", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}/mesh", api_results_mesh, "mesh", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}/volume", api_results_volume, "volume", HTTP_ROLE_READ},
  {"GET", "/api/v1/jobs", api_jobs_list, "jobs", HTTP_ROLE_READ},
  {"GET", "/api/v1/jobs/{id}", api_jobs_get, "jobs", HTTP_ROLE_READ},
  {"DELETE", "/api/v1/jobs/{id}", api_jobs_delete, "jobs", HTTP_ROLE_ADMIN},
  {"GET", "/api/v1/metrics", api_metrics_get, "metrics", HTTP_ROLE_METRICS},
  {"GET", "/api/v1/studies", api_studies_list, "studies", HTTP_ROLE_READ},
  {"GET", "/api/v1/studies/{uid}", api_studies_get, "study", HTTP_ROLE_READ},
  {"GET", "/api/v1/studies/{uid}/series", api_studies_series, "study_series", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}", api_series_get, "series", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}/instances", api_instances_list, "instances", HTTP_ROLE_READ},
  {"GET", "/api/v1/instances/{uid}", api_instances_get, "instance", HTTP_ROLE_READ},
  {"GET", "/api/v1/instances/{uid}/file", api_instances_file, "instance_file", HTTP_ROLE_READ},
  {"GET", "/api/v1/series/{uid}/report", api_report_get, "report", HTTP_ROLE_READ},
  {"GET", "/api/v1/schedule", api_schedule_get, "schedule", HTTP_ROLE_READ},
  /* the web viewer's files (no patient data: its API calls carry the token) */
  {"GET", "/", api_viewer_index, "viewer", HTTP_ROLE_OPEN},
  {"GET", "/assets/{name}", api_viewer_asset, "viewer", HTTP_ROLE_OPEN},
};
#define NROUTES (sizeof routes / sizeof routes[0])

struct http {
  struct MHD_Daemon *d;
  struct http_ctx *ctx;
  int data_fd;              /* the data directory (O_PATH), for openat */
  struct alog *alog;        /* NULL without a job queue */
  struct auth *auth;        /* the token check; NULL with http_auth none (every route open) */
  char *tls_cert, *tls_key; /* PEM text while HTTPS runs (owned), NULL for plain HTTP */
};

/* GnuTLS priority string of HTTPS: its defaults without the versions before TLS 1.2 */
#define TLS_PRIORITIES "NORMAL:-VERS-ALL:+VERS-TLS1.3:+VERS-TLS1.2"
/* Connection limits (docs/api.md "Errors"): one client address cannot take every connection (a
 * browser opens about 6), the process stays far below its descriptor limit, and a connection's
 * request line and headers are held in at most HTTP_CONN_MEMORY bytes. */
#define HTTP_CONN_MAX 512
#define HTTP_CONN_PER_IP 64
#define HTTP_CONN_MEMORY (64 * 1024)

/* One request: everything it owns is freed in on_completed. */
struct request {
  struct http *h;
  double t0;                    /* arrival (Unix s) */
  char peer[64];
  const struct route *route;    /* matched (method and path), or NULL */
  const char *log;              /* access-log name of the path's route (even on 405/413) */
  enum http_role path_role;     /* the lowest role among the path's routes (a 405 needs that) */
  char token[AUTH_NAME_MAX];    /* the name of the valid token sent, "" if none */
  char *path;                   /* copy of the path; parameters point into it */
  struct http_params params;
  char allow[64];               /* methods of the path when no route took the method */
  int path_known;
  char *body;                   /* NUL-terminated */
  size_t len, cap;
  int too_large;                /* body over HTTP_BODY_MAX: dropped, 413 */
  cJSON *json;                  /* parsed body (http_body_json) */
  int json_done;
  size_t json_bad_at;           /* invalid JSON: 1 + where cJSON stopped, else 0 */
  struct http_resp resp;
  struct MHD_Response *mresp;
  int64_t bytes;                /* body bytes of the answer (0 for HEAD) */
  int head;                     /* a HEAD request */
  char query_profile[32];
};

/* ---- pure helpers ---- */

const char *http_route_pattern(size_t i) { return i < NROUTES ? routes[i].pattern : NULL; }

int http_route_match(const char *pattern, char *path, struct http_params *out)
{
  struct http_params p;
  p.n = 0;
  char *ends[HTTP_MAX_PARAMS];
  const char *a = pattern;
  char *b = path;
  while (*a) {
    if (*a == '{') {
      const char *close = strchr(a, '}');
      if (!close || p.n == HTTP_MAX_PARAMS) return 0;
      char *seg_end = b;
      while (*seg_end && *seg_end != '/') seg_end++;
      if (seg_end == b) return 0;  /* an empty segment never matches a parameter */
      p.name[p.n] = a + 1;
      p.value[p.n] = b;
      ends[p.n] = seg_end;
      p.n++;
      a = close + 1;
      b = seg_end;
      continue;
    }
    if (*a != *b) return 0;
    a++;
    b++;
  }
  if (*b) return 0;
  /* matched: NUL-terminate each value; names end at their '}' (compared with their length) */
  for (int i = 0; i < p.n; i++) *ends[i] = 0;
  *out = p;
  return 1;
}

static const char *skip_ows(const char *s)
{
  while (*s == ' ' || *s == '\t') s++;
  return s;
}

/* Decimal digits at *s into *v (saturating at INT64_MAX); 0 if there is none. */
static int parse_digits(const char **s, int64_t *v)
{
  const char *p = *s;
  int64_t x = 0;
  if (!isdigit((unsigned char)*p)) return 0;
  for (; isdigit((unsigned char)*p); p++) {
    int d = *p - '0';
    x = x > (INT64_MAX - d) / 10 ? INT64_MAX : x * 10 + d;
  }
  *s = p;
  *v = x;
  return 1;
}

enum http_range http_range_parse(const char *hdr, int64_t size, int64_t *first, int64_t *last)
{
  if (!hdr) return HTTP_RANGE_NONE;
  const char *s = skip_ows(hdr);
  if (strncasecmp(s, "bytes", 5) != 0) return HTTP_RANGE_NONE;
  s = skip_ows(s + 5);
  if (*s != '=') return HTTP_RANGE_NONE;
  s = skip_ows(s + 1);
  if (strchr(s, ',')) return HTTP_RANGE_NONE;  /* several ranges: the whole, not multipart */
  int64_t a = -1, b = -1;
  if (*s == '-') {  /* suffix: the last n bytes */
    s++;
    if (!parse_digits(&s, &b)) return HTTP_RANGE_NONE;
    s = skip_ows(s);
    if (*s) return HTTP_RANGE_NONE;
    if (b == 0 || size == 0) return HTTP_RANGE_UNSAT;
    *first = b >= size ? 0 : size - b;
    *last = size - 1;
    return HTTP_RANGE_ONE;
  }
  if (!parse_digits(&s, &a) || *s != '-') return HTTP_RANGE_NONE;
  s++;
  int has_last = parse_digits(&s, &b);
  s = skip_ows(s);
  if (*s) return HTTP_RANGE_NONE;
  if (has_last && b < a) return HTTP_RANGE_NONE;  /* invalid: ignored (RFC 9110 14.1.1) */
  if (a >= size) return HTTP_RANGE_UNSAT;
  *first = a;
  *last = (!has_last || b >= size) ? size - 1 : b;
  return HTTP_RANGE_ONE;
}

/* Next entity tag of a list at *s: 1 with [*tag, *tag+*len) the quoted opaque tag (quotes
 * included) and *weak, 0 at the end, -1 on a syntax error. */
static int next_etag(const char **s, const char **tag, size_t *len, int *weak)
{
  const char *p = *s;
  while (*p == ' ' || *p == '\t' || *p == ',') p++;
  if (!*p) return 0;
  *weak = 0;
  if (p[0] == 'W' && p[1] == '/') { *weak = 1; p += 2; }
  if (*p != '"') return -1;
  const char *q = strchr(p + 1, '"');
  if (!q) return -1;
  *tag = p;
  *len = (size_t)(q - p) + 1;
  *s = q + 1;
  return 1;
}

int http_etag_match(const char *inm, const char *etag)
{
  if (!inm || !etag) return 0;
  const char *s = skip_ows(inm);
  if (s[0] == '*' && !*skip_ows(s + 1)) return 1;
  const char *e = etag;
  if (e[0] == 'W' && e[1] == '/') e += 2;
  size_t elen = strlen(e);
  const char *tag;
  size_t len;
  int weak, r;
  while ((r = next_etag(&s, &tag, &len, &weak)) == 1)
    if (len == elen && memcmp(tag, e, len) == 0) return 1;
  return 0;
}

int http_if_range_ok(const char *if_range, const char *etag, time_t last_modified)
{
  if (!if_range) return 1;
  const char *s = skip_ows(if_range);
  if (*s == '"' || (s[0] == 'W' && s[1] == '/')) {
    const char *tag;
    size_t len;
    int weak;
    if (next_etag(&s, &tag, &len, &weak) != 1 || weak) return 0;
    if (*skip_ows(s)) return 0;
    if (!etag || etag[0] != '"') return 0;  /* our tag must be strong too */
    return strlen(etag) == len && memcmp(tag, etag, len) == 0;
  }
  time_t t;
  if (http_date_parse(s, &t) != 0) return 0;
  return t == last_modified;
}

static const char wday_names[7][4] = {"Sun", "Mon", "Tue", "Wed", "Thu", "Fri", "Sat"};
static const char month_names[12][4] = {"Jan", "Feb", "Mar", "Apr", "May", "Jun",
                                        "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"};
static const char *const wday_long[7] = {"Sunday", "Monday", "Tuesday", "Wednesday",
                                         "Thursday", "Friday", "Saturday"};

void http_date_format(time_t t, char *buf, size_t n)
{
  struct tm tm;
  gmtime_r(&t, &tm);
  snprintf(buf, n, "%s, %02d %s %04d %02d:%02d:%02d GMT", wday_names[tm.tm_wday], tm.tm_mday,
           month_names[tm.tm_mon], tm.tm_year + 1900, tm.tm_hour, tm.tm_min, tm.tm_sec);
}

/* n decimal digits exactly (n2 = 0) or between n and n2; -1 if not. */
static int digits(const char **s, int n, int n2)
{
  int v = 0, k = 0;
  const char *p = *s;
  int max = n2 ? n2 : n;
  while (k < max && isdigit((unsigned char)*p)) { v = v * 10 + (*p - '0'); p++; k++; }
  if (k < n) return -1;
  *s = p;
  return v;
}

static int month_of(const char **s)
{
  for (int m = 0; m < 12; m++)
    if (strncmp(*s, month_names[m], 3) == 0) { *s += 3; return m; }
  return -1;
}

static int expect(const char **s, const char *lit)
{
  size_t n = strlen(lit);
  if (strncmp(*s, lit, n) != 0) return -1;
  *s += n;
  return 0;
}

static int hms(const char **s, struct tm *tm)
{
  if ((tm->tm_hour = digits(s, 2, 0)) < 0 || expect(s, ":") || (tm->tm_min = digits(s, 2, 0)) < 0 ||
      expect(s, ":") || (tm->tm_sec = digits(s, 2, 0)) < 0)
    return -1;
  return tm->tm_hour < 24 && tm->tm_min < 60 && tm->tm_sec < 61 ? 0 : -1;
}

int http_date_parse(const char *str, time_t *out)
{
  if (!str) return -1;
  const char *s = skip_ows(str);
  struct tm tm;
  memset(&tm, 0, sizeof tm);
  int wd = -1;
  for (int i = 0; i < 7; i++) {
    size_t ll = strlen(wday_long[i]);
    if (strncmp(s, wday_long[i], ll) == 0 && s[ll] == ',') { wd = i; s += ll; break; }
    if (strncmp(s, wday_names[i], 3) == 0 && (s[3] == ',' || s[3] == ' ')) { wd = i; s += 3; break; }
  }
  if (wd < 0) return -1;
  if (*s == ',') {
    s++;
    if (expect(&s, " ")) return -1;
    if ((tm.tm_mday = digits(&s, 2, 0)) < 0) return -1;
    if (*s == ' ') {  /* IMF-fixdate: 06 Nov 1994 08:49:37 GMT */
      s++;
      if ((tm.tm_mon = month_of(&s)) < 0 || expect(&s, " ")) return -1;
      int y = digits(&s, 4, 0);
      if (y < 0) return -1;
      tm.tm_year = y - 1900;
    } else if (*s == '-') {  /* RFC 850: 06-Nov-94 08:49:37 GMT */
      s++;
      if ((tm.tm_mon = month_of(&s)) < 0 || expect(&s, "-")) return -1;
      int y = digits(&s, 2, 0);
      if (y < 0) return -1;
      tm.tm_year = y < 70 ? y + 100 : y;  /* two-digit years: 1970-2069 */
    } else {
      return -1;
    }
    if (expect(&s, " ") || hms(&s, &tm) || expect(&s, " GMT")) return -1;
  } else {  /* asctime: Sun Nov  6 08:49:37 1994 */
    s++;
    if ((tm.tm_mon = month_of(&s)) < 0 || expect(&s, " ")) return -1;
    if (*s == ' ') s++;
    if ((tm.tm_mday = digits(&s, 1, 2)) < 0 || expect(&s, " ") || hms(&s, &tm) || expect(&s, " ")) return -1;
    int y = digits(&s, 4, 0);
    if (y < 0) return -1;
    tm.tm_year = y - 1900;
  }
  if (*skip_ows(s)) return -1;
  if (tm.tm_mday < 1 || tm.tm_mday > 31) return -1;
  *out = timegm(&tm);
  return 0;
}

/* ---- for handlers ---- */

static const char *status_code_name(unsigned status)
{
  switch (status) {
  case 400: return "bad_request";
  case 404: return "not_found";
  case 405: return "method_not_allowed";
  case 409: return "conflict";
  case 413: return "payload_too_large";
  case 416: return "range_not_satisfiable";
  case 422: return "unprocessable";
  case 503: return "unavailable";
  default: return status >= 500 ? "internal" : "error";
  }
}

static void resp_reset(struct http_resp *resp)
{
  cJSON_Delete(resp->body);
  resp->body = NULL;
  free(resp->text);
  resp->text = NULL;
  resp->text_len = 0;
}

int http_errorf(struct http_resp *resp, unsigned status, const char *code, const char *fmt, ...)
{
  char msg[1024];
  va_list ap;
  va_start(ap, fmt);
  vsnprintf(msg, sizeof msg, fmt, ap);
  va_end(ap);
  resp_reset(resp);
  resp->status = status;
  cJSON *o = cJSON_CreateObject();
  cJSON *e = o ? cJSON_AddObjectToObject(o, "error") : NULL;
  if (!e || !cJSON_AddStringToObject(e, "code", code ? code : status_code_name(status)) ||
      !cJSON_AddStringToObject(e, "message", msg)) {
    cJSON_Delete(o);
    o = NULL;  /* send_answer turns a missing body into 500 out of memory */
  }
  resp->body = o;
  return 0;
}

int http_error(struct http_resp *resp, unsigned status, const char *msg)
{
  return http_errorf(resp, status, NULL, "%s", msg);
}

int http_json(struct http_resp *resp, unsigned status, struct cJSON *body)
{
  resp_reset(resp);
  if (!body) return http_error(resp, 500, "out of memory");
  resp->status = status;
  resp->body = body;
  return 0;
}

int http_text(struct http_resp *resp, unsigned status, const char *content_type, char *text, size_t len)
{
  resp_reset(resp);
  if (!text) return http_error(resp, 500, "out of memory");
  resp->status = status;
  resp->text = text;
  resp->text_len = len;
  snprintf(resp->content_type, sizeof resp->content_type, "%s", content_type);
  return 0;
}

int http_header_add(struct http_resp *resp, const char *name, const char *fmt, ...)
{
  if (resp->nheaders >= HTTP_MAX_HEADERS || strlen(name) >= sizeof resp->headers[0].name) return TP_ERANGE;
  struct http_header *hd = &resp->headers[resp->nheaders];
  va_list ap;
  va_start(ap, fmt);
  int n = vsnprintf(hd->value, sizeof hd->value, fmt, ap);
  va_end(ap);
  if (n < 0 || (size_t)n >= sizeof hd->value) return TP_ERANGE;
  strcpy(hd->name, name);
  resp->nheaders++;
  return 0;
}

static const char *param_of(const struct http_params *p, const char *name)
{
  size_t n = strlen(name);
  for (int i = 0; i < p->n; i++)
    if (strncmp(p->name[i], name, n) == 0 && p->name[i][n] == '}') return p->value[i];
  return NULL;
}

const char *http_param(const struct http_req *req, const char *name) { return param_of(&req->params, name); }

struct query_find { const char *key; const char *value; int found; };

static enum MHD_Result on_query_arg(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
  (void)kind;
  struct query_find *q = cls;
  if (strcmp(key, q->key) != 0) return MHD_YES;
  q->found = 1;
  q->value = value ? value : "";
  return MHD_NO;
}

const char *http_query(const struct http_req *req, const char *key)
{
  if (!req->conn) return NULL;
  struct query_find q = {key, NULL, 0};
  MHD_get_connection_values(req->conn, MHD_GET_ARGUMENT_KIND, on_query_arg, &q);
  return q.found ? q.value : NULL;
}

struct query_each { int (*cb)(void *, const char *, const char *); void *arg; int rc; };

static enum MHD_Result on_query_each(void *cls, enum MHD_ValueKind kind, const char *key, const char *value)
{
  (void)kind;
  struct query_each *q = cls;
  q->rc = q->cb(q->arg, key, value ? value : "");
  return q->rc ? MHD_NO : MHD_YES;
}

int http_query_each(const struct http_req *req, int (*cb)(void *arg, const char *key, const char *value), void *arg)
{
  if (!req->conn) return 0;
  struct query_each q = {cb, arg, 0};
  MHD_get_connection_values(req->conn, MHD_GET_ARGUMENT_KIND, on_query_each, &q);
  return q.rc;
}

const char *http_header(const struct http_req *req, const char *name)
{
  if (!req->conn) return NULL;
  return MHD_lookup_connection_value(req->conn, MHD_HEADER_KIND, name);
}

int http_body_json(const struct http_req *req, struct http_resp *resp, const struct cJSON **out)
{
  struct request *r = req->impl;
  *out = NULL;
  if (!r->json_done) {
    r->json_done = 1;
    if (r->len) {
      const char *end = NULL;
      r->json = cJSON_ParseWithLengthOpts(r->body, r->len, &end, 0);
      if (!r->json) r->json_bad_at = end && end >= r->body ? (size_t)(end - r->body) + 1 : 1;
    }
  }
  if (r->json_bad_at) {
    http_errorf(resp, 400, "invalid_json", "request body is not valid JSON (at byte %zu)", r->json_bad_at - 1);
    return TP_EINVAL;
  }
  *out = r->json;
  return 0;
}

/* ---- files ---- */

/* Opens rel (under root: "results/" or "dicom/", plain components) below dfd without following
 * any symbolic link: 0 and *fd, TP_EPATH for a path we never serve, TP_ENOENT if absent, TP_EIO. */
static int open_below(int dfd, const char *root, const char *rel, int *fd)
{
  char buf[1024];
  *fd = -1;
  if ((strcmp(root, "results/") != 0 && strcmp(root, "dicom/") != 0) || strncmp(rel, root, strlen(root)) != 0 ||
      strlen(rel) >= sizeof buf)
    return TP_EPATH;
  strcpy(buf, rel);
  int cur = dfd, rc = 0;
  char *save = NULL, *comp = strtok_r(buf, "/", &save);
  /* strtok_r folds "//": check the text itself has no empty component */
  if (strstr(rel, "//") || rel[strlen(rel) - 1] == '/') return TP_EPATH;
  while (comp) {
    char *next = strtok_r(NULL, "/", &save);
    if (strcmp(comp, ".") == 0 || strcmp(comp, "..") == 0) { rc = TP_EPATH; break; }
    int flags = O_RDONLY | O_NOFOLLOW | O_CLOEXEC | (next ? O_DIRECTORY : O_NONBLOCK);
    int nfd = openat(cur, comp, flags);
    int e = errno;
    if (cur != dfd) close(cur);
    cur = dfd;
    if (nfd < 0) {
      rc = e == ENOENT ? TP_ENOENT : (e == ELOOP || e == ENOTDIR) ? TP_EPATH : TP_EIO;
      break;
    }
    if (!next) { *fd = nfd; return 0; }
    cur = nfd;
    comp = next;
  }
  if (cur != dfd) close(cur);
  return rc ? rc : TP_EPATH;
}

/* http_resp_file and http_resp_dicom_file: f below root ("results/" or "dicom/"). */
static int resp_file_under(const struct http_req *req, struct http_resp *resp, const struct http_file *f,
                           const char *root)
{
  struct request *r = req->impl;
  int fd = -1;
  int rc = open_below(r->h->data_fd, root, f->rel_path, &fd);
  if (rc == TP_EPATH) {
    log_warn("http", "file path refused path=\"%s\"", f->rel_path);
    return http_errorf(resp, 500, "unsafe_path", "the file's path is refused");
  }
  struct stat st;
  if (rc == 0 && fstat(fd, &st) != 0) rc = TP_EIO;
  if (rc == 0 && !S_ISREG(st.st_mode)) rc = TP_EIO;  /* a directory or a device: not a result */
  if (rc == 0 && (int64_t)st.st_size != f->size) rc = TP_ENOENT;  /* being replaced */
  if (rc) {
    if (fd >= 0) close(fd);
    if (rc == TP_EIO) log_warn("http", "file not readable or not a regular file path=\"%s\"", f->rel_path);
    if (strcmp(root, "dicom/") == 0) http_errorf(resp, 503, "file_replaced", "file being replaced, retry");
    else http_errorf(resp, 503, "result_replaced", "result being replaced, retry");
    http_header_add(resp, "Retry-After", "1");
    return 0;
  }
  char etag[72], lm[32];  /* a hash of up to 64 hex digits (SHA-256 rows of schema version 1) */
  snprintf(etag, sizeof etag, "\"%s\"", f->hash);
  time_t mtime = (time_t)f->mtime;
  http_date_format(mtime, lm, sizeof lm);
  resp_reset(resp);
  http_header_add(resp, "ETag", "%s", etag);
  http_header_add(resp, "Last-Modified", "%s", lm);
  http_header_add(resp, "Cache-Control", "no-cache");
  const char *inm = http_header(req, "If-None-Match");
  const char *ims = http_header(req, "If-Modified-Since");
  time_t t;
  if (inm ? http_etag_match(inm, etag) : (ims && http_date_parse(ims, &t) == 0 && mtime <= t)) {
    /* answered with the file's response, which MHD sends without its body: the Content-Length of
     * a 304 is then the 200's (RFC 9110 8.6), where an empty response would say 0 */
    resp->status = 304;
    resp->fd = fd;
    resp->off = 0;
    resp->len = f->size;
    return 0;
  }
  http_header_add(resp, "Accept-Ranges", "bytes");
  int64_t a = 0, b = f->size - 1;
  enum http_range rg = HTTP_RANGE_NONE;
  const char *range = http_header(req, "Range");
  if (range && http_if_range_ok(http_header(req, "If-Range"), etag, mtime))
    rg = http_range_parse(range, f->size, &a, &b);
  if (rg == HTTP_RANGE_UNSAT) {
    close(fd);
    http_errorf(resp, 416, "range_not_satisfiable", "no byte of the range is in the %" PRId64 "-byte file",
                f->size);
    http_header_add(resp, "Content-Range", "bytes */%" PRId64, f->size);
    return 0;
  }
  http_header_add(resp, "Content-Disposition", "attachment; filename=\"%s\"", f->filename);
  if (rg == HTTP_RANGE_ONE) {
    resp->status = 206;
    http_header_add(resp, "Content-Range", "bytes %" PRId64 "-%" PRId64 "/%" PRId64, a, b, f->size);
  } else {
    resp->status = 200;
    a = 0;
    b = f->size - 1;
  }
  resp->fd = fd;
  resp->off = a;
  resp->len = b - a + 1;
  snprintf(resp->content_type, sizeof resp->content_type, "%s", f->content_type);
  return 0;
}

int http_resp_file(const struct http_req *req, struct http_resp *resp, const struct http_file *f)
{
  return resp_file_under(req, resp, f, "results/");
}

int http_resp_dicom_file(const struct http_req *req, struct http_resp *resp, const struct http_file *f)
{
  return resp_file_under(req, resp, f, "dicom/");
}

/* ---- the request's life ---- */

static double now_s(void)
{
  struct timeval tv;
  gettimeofday(&tv, NULL);
  return (double)tv.tv_sec + tv.tv_usec / 1e6;
}

/* A body's mapping: base and length as mmap gave them (page-aligned), for munmap. */
struct body_map {
  void *base;
  size_t len;
};

static void unmap_body(void *cls)
{
  struct body_map *bm = cls;
  munmap(bm->base, bm->len);
  free(bm);
}

/* [off, off + len) of fd (len > 0) as an MHD buffer response over a shared read-only mapping
 * (see the top of this file), or NULL (the caller then sends the descriptor). fd stays the
 * caller's: the mapping holds the file on its own. */
static struct MHD_Response *map_body(int fd, int64_t off, int64_t len)
{
  long page = sysconf(_SC_PAGESIZE);
  if (page <= 0 || off < 0 || len <= 0 || (uint64_t)len > SIZE_MAX - (uint64_t)page) return NULL;
  int64_t start = off - off % page;
  struct body_map *bm = malloc(sizeof *bm);
  if (!bm) return NULL;
  bm->len = (size_t)(off - start + len);
  bm->base = mmap(NULL, bm->len, PROT_READ, MAP_SHARED, fd, (off_t)start);
  if (bm->base == MAP_FAILED) {
    log_debug("http", "mmap of a file body failed, sending the descriptor: %s", strerror(errno));
    free(bm);
    return NULL;
  }
  struct MHD_Response *m =
    MHD_create_response_from_buffer_with_free_callback_cls((size_t)len, (char *)bm->base + (off - start), unmap_body, bm);
  if (!m) unmap_body(bm);
  return m;
}

static enum MHD_Result send_answer(struct MHD_Connection *c, struct request *r)
{
  struct http_resp *rs = &r->resp;
  struct MHD_Response *m = NULL;
  if (!rs->status) rs->status = 500;
  if (rs->fd >= 0 && !r->h->tls_cert && !r->head && (rs->status == 200 || rs->status == 206) && rs->len > HTTP_CONN_MEMORY &&
      (m = map_body(rs->fd, rs->off, rs->len))) {
    close(rs->fd);
    rs->fd = -1;
    r->bytes = rs->len;
    if (rs->content_type[0]) MHD_add_response_header(m, "Content-Type", rs->content_type);
  }
  if (rs->fd >= 0) {
    m = MHD_create_response_from_fd_at_offset64((uint64_t)rs->len, rs->fd, (uint64_t)rs->off);
    if (!m) {
      close(rs->fd);
      rs->fd = -1;
      http_error(rs, 500, "out of memory");
    } else {
      rs->fd = -1;  /* the MHD response owns it now */
      r->bytes = rs->status == 304 ? 0 : rs->len;
      if (rs->content_type[0]) MHD_add_response_header(m, "Content-Type", rs->content_type);
    }
  }
  if (!m && rs->text) {
    m = MHD_create_response_from_buffer(rs->text_len, rs->text, MHD_RESPMEM_MUST_FREE);
    if (m) {
      rs->text = NULL;  /* the MHD response owns it now */
      r->bytes = (int64_t)rs->text_len;
      MHD_add_response_header(m, "Content-Type", rs->content_type);
    } else {
      http_error(rs, 500, "out of memory");
    }
  }
  if (!m) {
    char *text = rs->body ? cJSON_PrintUnformatted(rs->body) : NULL;
    if (!text) {
      static const char oom[] = "{\"error\":{\"code\":\"internal\",\"message\":\"out of memory\"}}";
      m = MHD_create_response_from_buffer(sizeof oom - 1, (void *)oom, MHD_RESPMEM_PERSISTENT);
      rs->status = 500;
      rs->nheaders = 0;
      r->bytes = sizeof oom - 1;
    } else {
      size_t n = strlen(text);
      m = MHD_create_response_from_buffer(n, text, MHD_RESPMEM_MUST_FREE);
      if (!m) free(text);
      r->bytes = (int64_t)n;
    }
    if (m) MHD_add_response_header(m, "Content-Type", "application/json");
  }
  if (!m) return MHD_NO;
  for (int i = 0; i < rs->nheaders; i++) MHD_add_response_header(m, rs->headers[i].name, rs->headers[i].value);
  if (rs->status == 405 && r->allow[0]) MHD_add_response_header(m, "Allow", r->allow);
  r->mresp = m;
  log_debug("http", "request path=%s status=%u bytes=%" PRId64, r->path ? r->path : "", rs->status, r->bytes);
  return MHD_queue_response(c, rs->status, m);
}

/* Finds the route of (method, path): r->route and r->params, or r->path_known and r->allow. */
static int match_route(struct request *r, const char *url, const char *method)
{
  size_t n = strlen(url);
  char *scratch = malloc(n + 1);
  if (!scratch) return TP_ENOMEM;
  int head = strcmp(method, "HEAD") == 0;
  for (size_t i = 0; i < NROUTES; i++) {
    struct http_params p;
    memcpy(scratch, url, n + 1);
    if (!http_route_match(routes[i].pattern, scratch, &p)) continue;
    if (!r->path_known) r->log = routes[i].log;
    if (!r->path_known || routes[i].role < r->path_role) r->path_role = routes[i].role;
    r->path_known = 1;
    const char *m = routes[i].method;
    if (!r->route && (strcmp(m, method) == 0 || (head && strcmp(m, "GET") == 0))) {
      r->route = &routes[i];
      r->path = scratch;
      r->params = p;
      r->log = routes[i].log;
      scratch = malloc(n + 1);
      if (!scratch) return TP_ENOMEM;
    }
    char one[16];
    snprintf(one, sizeof one, strcmp(m, "GET") == 0 ? "GET, HEAD" : "%s", m);
    if (strlen(r->allow) + strlen(one) + 3 < sizeof r->allow) {
      if (r->allow[0]) strcat(r->allow, ", ");
      strcat(r->allow, one);
    }
  }
  free(scratch);
  return 0;
}

static void peer_of(struct MHD_Connection *c, char *buf, size_t n)
{
  snprintf(buf, n, "%s", "");
  const union MHD_ConnectionInfo *ci = MHD_get_connection_info(c, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
  if (!ci || !ci->client_addr) return;
  const struct sockaddr *sa = ci->client_addr;
  if (sa->sa_family == AF_INET) inet_ntop(AF_INET, &((const struct sockaddr_in *)sa)->sin_addr, buf, (socklen_t)n);
  else if (sa->sa_family == AF_INET6)
    inet_ntop(AF_INET6, &((const struct sockaddr_in6 *)sa)->sin6_addr, buf, (socklen_t)n);
}

/* The job and result routes (by their access-log names, which the scheduler counts): without a
 * job queue they answer 503. */
static int needs_queue(const char *log)
{
  static const char *const names[] = {"jobs", "results", "mask", "mesh", "volume"};
  for (size_t i = 0; log && i < sizeof names / sizeof names[0]; i++)
    if (strcmp(log, names[i]) == 0) return 1;
  return 0;
}

/* The access check (http_auth token; docs/api.md "Access control"), at the first call, after
 * routing: an OPEN route (and METRICS with metrics_auth none) needs nothing; every other
 * request, a route's, another method's on a protected path (405) or an unknown path's under
 * /api/ (404), needs a valid token, so that a client without one learns nothing of the API's
 * routes: 401 there. An unknown path outside /api/ (a browser's /favicon.ico beside the
 * viewer's open files) stays 404. With a valid token the route's role decides (a read token on
 * an ADMIN route: 403), and a 404 or 405 stays that. Returns 1 with r->resp set when refused;
 * r->token gets the token's name. */
static enum auth_role role_needed(const struct http *h, enum http_role role)
{
  switch (role) {
  case HTTP_ROLE_OPEN: return AUTH_ROLE_NONE;
  case HTTP_ROLE_ADMIN: return AUTH_ROLE_ADMIN;
  case HTTP_ROLE_METRICS: return h->ctx->cfg->metrics_auth == CFG_AUTH_TOKEN ? AUTH_ROLE_READ : AUTH_ROLE_NONE;
  default: return AUTH_ROLE_READ;
  }
}

static int refused(struct http *h, struct MHD_Connection *c, struct request *r, const char *url)
{
  enum auth_role need = r->route ? role_needed(h, r->route->role)
                        : r->path_known ? role_needed(h, r->path_role)
                        : strncmp(url, "/api/", 5) == 0 ? AUTH_ROLE_READ : AUTH_ROLE_NONE;
  const char *hdr = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
  if (need == AUTH_ROLE_NONE) {  /* open: a token sent still names the caller in the access log */
    if (hdr && auth_check(h->auth, hdr, AUTH_ROLE_READ, r->token, sizeof r->token) != AUTH_OK) r->token[0] = 0;
    return 0;
  }
  enum auth_verdict v = auth_check(h->auth, hdr, need, r->token, sizeof r->token);
  if (v == AUTH_OK) return 0;
  if (v == AUTH_FORBIDDEN) {
    http_errorf(&r->resp, 403, "forbidden", "the token \"%s\" (role read) may not %s here", r->token,
                r->head ? "HEAD" : r->route ? r->route->method : "do this");
    return 1;
  }
  http_errorf(&r->resp, 401, "unauthorized", "%s", v == AUTH_MISSING ? "a bearer token is required (Authorization: Bearer <token>)"
                                                                   : "the bearer token is malformed, unknown or revoked");
  http_header_add(&r->resp, "WWW-Authenticate", v == AUTH_MISSING ? "Bearer realm=\"tetrapacs\""
                                                                 : "Bearer realm=\"tetrapacs\", error=\"invalid_token\"");
  return 1;
}

static enum MHD_Result on_request(void *cls, struct MHD_Connection *c, const char *url,
                                  const char *method, const char *version, const char *upload,
                                  size_t *upload_size, void **con_cls)
{
  (void)version;
  struct http *h = cls;
  struct request *r = *con_cls;
  if (!r) {  /* first call: headers only */
    r = calloc(1, sizeof *r);
    if (!r) return MHD_NO;
    r->h = h;
    r->t0 = now_s();
    r->resp.fd = -1;
    r->head = strcmp(method, "HEAD") == 0;
    *con_cls = r;
    peer_of(c, r->peer, sizeof r->peer);
    if (match_route(r, url, method) != 0) return MHD_NO;
    const char *prof = MHD_lookup_connection_value(c, MHD_GET_ARGUMENT_KIND, "profile");
    snprintf(r->query_profile, sizeof r->query_profile, "%s", prof ? prof : "");
    if (h->auth && refused(h, c, r, url)) return send_answer(c, r);  /* before the body is read */
    const char *cl = MHD_lookup_connection_value(c, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl) {
      const char *s = cl;
      int64_t v;
      if (parse_digits(&s, &v) && v > HTTP_BODY_MAX) {
        /* refused before reading it: MHD closes the connection after the answer */
        http_errorf(&r->resp, 413, "payload_too_large", "request body over %d bytes", HTTP_BODY_MAX);
        return send_answer(c, r);
      }
    }
    return MHD_YES;
  }
  if (*upload_size) {
    size_t n = *upload_size;
    *upload_size = 0;
    if (r->too_large) return MHD_YES;
    if (r->len + n > HTTP_BODY_MAX) {
      r->too_large = 1;
      free(r->body);
      r->body = NULL;
      r->len = r->cap = 0;
      return MHD_YES;
    }
    if (r->len + n + 1 > r->cap) {
      size_t cap = r->cap ? r->cap : 4096;
      while (cap < r->len + n + 1) cap *= 2;
      char *b = realloc(r->body, cap);
      if (!b) return MHD_NO;
      r->body = b;
      r->cap = cap;
    }
    memcpy(r->body + r->len, upload, n);
    r->len += n;
    r->body[r->len] = 0;
    return MHD_YES;
  }
  if (r->mresp) return MHD_YES;  /* answered early (413) */
  if (r->too_large) {
    http_errorf(&r->resp, 413, "payload_too_large", "request body over %d bytes", HTTP_BODY_MAX);
  } else if (r->route) {
    struct http_req q = {method, r->path, h->ctx, r->params, r->body, r->len, c, r};
    if (!h->ctx->jobq && needs_queue(r->route->log))
      http_errorf(&r->resp, 503, "unavailable", "the job queue is not running");
    else
      r->route->handler(&q, &r->resp);
  } else if (r->path_known) {
    http_errorf(&r->resp, 405, "method_not_allowed", "%s is not allowed here (allowed: %s)", method, r->allow);
  } else {
    http_errorf(&r->resp, 404, "not_found", "no such resource");
  }
  return send_answer(c, r);
}

/* Every request's access-log row: the route's name (the table's log column; a route without
 * one: its pattern after /api/v1/; no route: "unknown"), the series of a /series/{uid} path (or
 * the handler's resp.log_series), the token's name. */
static void log_access(struct http *h, struct request *r)
{
  struct jobq_access a;
  memset(&a, 0, sizeof a);
  a.at = r->t0;
  const char *name = r->log;
  if (!name && r->route) name = strncmp(r->route->pattern, "/api/v1/", 8) == 0 ? r->route->pattern + 8 : r->route->pattern;
  snprintf(a.route, sizeof a.route, "%s", name ? name : "unknown");
  const char *uid = r->resp.log_series;
  if (!uid[0] && r->route && strncmp(r->route->pattern, "/api/v1/series/{uid}", 20) == 0) uid = param_of(&r->params, "uid");
  snprintf(a.series_uid, sizeof a.series_uid, "%s", uid ? uid : "");
  snprintf(a.profile, sizeof a.profile, "%s", r->resp.log_profile[0] ? r->resp.log_profile : r->query_profile);
  snprintf(a.requester, sizeof a.requester, "%s", r->peer);
  snprintf(a.token_name, sizeof a.token_name, "%s", r->token);
  a.status = (int)r->resp.status;
  a.bytes = r->head ? 0 : r->bytes;
  a.latency_ms = (now_s() - r->t0) * 1000.0;
  alog_add(h->alog, &a);
}

static void on_completed(void *cls, struct MHD_Connection *c, void **con_cls, enum MHD_RequestTerminationCode toe)
{
  (void)c;
  (void)toe;
  struct http *h = cls;
  struct request *r = *con_cls;
  if (!r) return;
  *con_cls = NULL;
  if (h->alog) log_access(h, r);
  metrics_http(r->route ? (r->head ? "HEAD" : r->route->method) : "other", r->route ? r->route->pattern : "other",
               r->resp.status, now_s() - r->t0);
  if (r->resp.fd >= 0) close(r->resp.fd);
  free(r->resp.text);
  cJSON_Delete(r->resp.body);
  cJSON_Delete(r->json);
  if (r->mresp) MHD_destroy_response(r->mresp);
  free(r->body);
  free(r->path);
  free(r);
}

static void on_mhd_log(void *cls, const char *fmt, va_list ap)
{
  (void)cls;
  char buf[512];
  vsnprintf(buf, sizeof buf, fmt, ap);
  log_warn("http", "libmicrohttpd: %s", buf);
}

/* The whole of a PEM file (what = the config key, for the message): 0 and *out (malloc'ed,
 * NUL-terminated), or TP_EIO / TP_ERANGE / TP_ENOMEM with err naming the file. */
static int read_pem(const char *what, const char *path, char **out, char *err, size_t errlen)
{
  *out = NULL;
  FILE *f = fopen(path, "rb");
  if (!f) {
    snprintf(err, errlen, "%s: cannot read %s: %s", what, path, strerror(errno));
    return TP_EIO;
  }
  size_t cap = 65536, n = 0;
  char *buf = malloc(cap + 1);
  int rc = buf ? 0 : TP_ENOMEM;
  while (!rc) {
    size_t k = fread(buf + n, 1, cap - n, f);
    n += k;
    if (n == cap) {
      /* a certificate chain is a few kilobytes: a megabyte is not one */
      if (cap >= (1u << 20)) { rc = TP_ERANGE; snprintf(err, errlen, "%s: %s is over 1 MiB", what, path); break; }
      char *b = realloc(buf, cap * 2 + 1);
      if (!b) { rc = TP_ENOMEM; break; }
      buf = b;
      cap *= 2;
      continue;
    }
    if (ferror(f)) { rc = TP_EIO; snprintf(err, errlen, "%s: cannot read %s: %s", what, path, strerror(errno)); }
    break;
  }
  fclose(f);
  if (!rc && !strstr(buf, "-----BEGIN ")) {
    buf[n] = 0;
    rc = TP_ECONFIG;
    snprintf(err, errlen, "%s: %s is not a PEM file", what, path);
  }
  if (rc) { free(buf); return rc; }
  buf[n] = 0;
  *out = buf;
  return 0;
}

/* The certificate and key say what is wrong with them before GnuTLS would only fail (MHD logs
 * "Failed to initialize TLS support"): read with libcrypto, which the server links already.
 * 0, or TP_ECONFIG with err naming the file. An expired certificate is only warned about: the
 * clients decide, and a test CA may be short-lived. */
static int check_pair(const struct cfg *cfg, const char *cert_pem, const char *key_pem, char *err, size_t errlen)
{
  int rc = TP_ECONFIG;
  BIO *cb = BIO_new_mem_buf(cert_pem, -1), *kb = BIO_new_mem_buf(key_pem, -1);
  X509 *x = cb ? PEM_read_bio_X509(cb, NULL, NULL, NULL) : NULL;
  EVP_PKEY *k = kb ? PEM_read_bio_PrivateKey(kb, NULL, NULL, (void *)"") : NULL;
  if (!cb || !kb) {
    rc = TP_ENOMEM;
    snprintf(err, errlen, "out of memory");
  } else if (!x) {
    snprintf(err, errlen, "http_tls_cert: no certificate in %s", cfg->http_tls_cert);
  } else if (!k) {
    snprintf(err, errlen, "http_tls_key: no private key in %s (or one encrypted with a passphrase)", cfg->http_tls_key);
  } else if (X509_check_private_key(x, k) != 1) {
    snprintf(err, errlen, "http_tls_key: %s is not the key of the certificate in %s", cfg->http_tls_key,
             cfg->http_tls_cert);
  } else {
    rc = 0;
    if (X509_cmp_current_time(X509_get0_notAfter(x)) < 0)
      log_warn("http", "the HTTPS certificate has expired cert=%s", cfg->http_tls_cert);
  }
  X509_free(x);
  EVP_PKEY_free(k);
  BIO_free(cb);
  BIO_free(kb);
  return rc;
}

int http_start(struct http_ctx *ctx, struct http **out, char *err, size_t errlen)
{
  *out = NULL;
  int rc = 0;
  const struct cfg *cfg = ctx->cfg;
  struct http *h = calloc(1, sizeof *h);
  if (!h) return TP_ENOMEM;
  h->ctx = ctx;
  h->data_fd = -1;
  const char *bind = cfg->http_bind;
  /* poll, not epoll: with MHD_USE_EPOLL, libmicrohttpd 0.9.75's pool workers that reached their
     share of HTTP_CONN_MAX kept those connections after the clients closed them (CLOSE-WAIT,
     never timed out) and stopped accepting (api_abuse.sh); poll over at most 128 per worker */
  unsigned int flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_ERROR_LOG | MHD_USE_POLL;
  struct sockaddr_storage ss;
  struct sockaddr_in *sa4 = (struct sockaddr_in *)&ss;
  struct sockaddr_in6 *sa6 = (struct sockaddr_in6 *)&ss;
  memset(&ss, 0, sizeof ss);
  if (inet_pton(AF_INET, bind, &sa4->sin_addr) == 1) {
    sa4->sin_family = AF_INET;
    sa4->sin_port = htons((uint16_t)cfg->http_port);
  } else if (inet_pton(AF_INET6, bind, &sa6->sin6_addr) == 1) {
    sa6->sin6_family = AF_INET6;
    sa6->sin6_port = htons((uint16_t)cfg->http_port);
    /* "::" means every address: IPv4 too (IPV6_V6ONLY off), as a listener on 0.0.0.0 would */
    flags |= IN6_IS_ADDR_UNSPECIFIED(&sa6->sin6_addr) ? MHD_USE_DUAL_STACK : MHD_USE_IPv6;
  } else {
    snprintf(err, errlen, "http_bind: bad address %s (a numeric IPv4 or IPv6 address)", bind);
    rc = TP_ECONFIG;
    goto fail;
  }
  /* HTTPS: the options go in an array, empty for plain HTTP */
  struct MHD_OptionItem tls[4];
  memset(tls, 0, sizeof tls);
  tls[0].option = MHD_OPTION_END;
  if (cfg->http_tls_cert[0]) {
    if (MHD_is_feature_supported(MHD_FEATURE_TLS) != MHD_YES) {
      snprintf(err, errlen, "http_tls_cert: this libmicrohttpd is built without TLS (GnuTLS); HTTPS is not available");
      rc = TP_ENOTSUP;
      goto fail;
    }
    if ((rc = read_pem("http_tls_cert", cfg->http_tls_cert, &h->tls_cert, err, errlen)) ||
        (rc = read_pem("http_tls_key", cfg->http_tls_key, &h->tls_key, err, errlen)) ||
        (rc = check_pair(cfg, h->tls_cert, h->tls_key, err, errlen)))
      goto fail;
    flags |= MHD_USE_TLS;
    tls[0] = (struct MHD_OptionItem){MHD_OPTION_HTTPS_MEM_CERT, 0, h->tls_cert};
    tls[1] = (struct MHD_OptionItem){MHD_OPTION_HTTPS_MEM_KEY, 0, h->tls_key};
    /* GnuTLS priorities: its defaults, TLS 1.2 and 1.3 only */
    tls[2] = (struct MHD_OptionItem){MHD_OPTION_HTTPS_PRIORITIES, 0, (void *)TLS_PRIORITIES};
    tls[3] = (struct MHD_OptionItem){MHD_OPTION_END, 0, NULL};
  }
  h->data_fd = open(cfg->data_dir, O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (h->data_fd < 0) {
    snprintf(err, errlen, "cannot open the data directory %s: %s", cfg->data_dir, strerror(errno));
    rc = TP_EIO;
    goto fail;
  }
  if (ctx->jobq && (rc = alog_start(ctx->jobq, &h->alog))) {
    snprintf(err, errlen, "cannot start the access log: %s", tp_strerror(rc));
    goto fail;
  }
  if (cfg->http_auth == CFG_AUTH_TOKEN) {
    /* the tokens of the index (refreshed every second: a revocation holds within about 1 s) */
    char db[4200], why[512] = "";
    snprintf(db, sizeof db, "%s/index.sqlite", cfg->data_dir);
    if ((rc = auth_open(db, 1000, &h->auth, why, sizeof why))) {
      snprintf(err, errlen, "cannot read the API tokens: %s", why);
      goto fail;
    }
  }
  h->d = MHD_start_daemon(flags, (uint16_t)cfg->http_port, NULL, NULL, on_request, h,
                          MHD_OPTION_EXTERNAL_LOGGER, on_mhd_log, NULL,
                          MHD_OPTION_NOTIFY_COMPLETED, on_completed, h,
                          MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&ss,
                          MHD_OPTION_THREAD_POOL_SIZE, (unsigned int)4,
                          /* inactivity, not duration: no byte moved either way for this long (a
                             slowloris, an unfinished body, a reader that stopped) closes it */
                          MHD_OPTION_CONNECTION_TIMEOUT, (unsigned int)cfg->http_timeout_s,
                          /* the request line and headers must fit this pool, or MHD itself
                             answers 431 (HTML body) and closes; bodies stream through it */
                          MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)HTTP_CONN_MEMORY,
                          MHD_OPTION_CONNECTION_LIMIT, (unsigned int)HTTP_CONN_MAX,
                          MHD_OPTION_PER_IP_CONNECTION_LIMIT, (unsigned int)HTTP_CONN_PER_IP,
                          MHD_OPTION_ARRAY, tls,
                          MHD_OPTION_END);
  if (!h->d) {
    snprintf(err, errlen, "cannot listen on %s%s%s:%d%s (port in use%s?)", ss.ss_family == AF_INET6 ? "[" : "",
             bind, ss.ss_family == AF_INET6 ? "]" : "", cfg->http_port, h->tls_cert ? " with TLS" : "",
             h->tls_cert ? ", or a certificate and key that do not load" : "");
    rc = TP_EIO;
    goto fail;
  }
  if (h->tls_cert) log_info("http", "HTTPS cert=%s key=%s", cfg->http_tls_cert, cfg->http_tls_key);
  *out = h;
  return 0;
fail:
  auth_close(h->auth);
  alog_stop(h->alog);
  if (h->data_fd >= 0) close(h->data_fd);
  free(h->tls_cert);
  free(h->tls_key);
  free(h);
  return rc;
}

void http_stop(struct http *h)
{
  if (!h) return;
  MHD_stop_daemon(h->d);
  alog_stop(h->alog);  /* after the daemon: every completed request has queued its row */
  auth_close(h->auth);
  if (h->data_fd >= 0) close(h->data_fd);
  free(h->tls_cert);
  free(h->tls_key);
  free(h);
}
