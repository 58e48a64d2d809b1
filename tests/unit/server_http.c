/* Unit tests for server/http.c, api_jobs.c, api_results.c and alog.c.
 *
 * The pure parts without a socket: route matching with parameters, Range against sizes (edge
 * cases of RFC 9110 14.1.2), If-None-Match and If-Range, the IMF-fixdate formatter and the
 * three date forms. Then the real daemon on a loopback port, over plain sockets, with an
 * in-memory job queue and index (struct jobq_ops / struct idx_ops backends of this file) and a
 * temporary data directory: files served whole, in ranges and conditionally from DATA/results,
 * refused outside it (traversal in the URL, a row naming "..", a symbolic link, a size that is
 * not the row's), the error format, 404/405/413, the 202 that creates a job and kicks the pool,
 * 422 after a failed job, and the access-log rows written by the flusher. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "alog.h"
#include "http.h"
#include "jobq.h"
#include "tp_test.h"
#include "tp_err.h"

#include <arpa/inet.h>
#include <cjson/cJSON.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

/* ---- pure helpers ---- */

static void route_match(void **state)
{
  (void)state;
  struct http_params p;
  char path[128];
  strcpy(path, "/api/v1/series/1.2.3/mask");
  assert_int_equal(http_route_match("/api/v1/series/{uid}/mask", path, &p), 1);
  assert_int_equal(p.n, 1);
  assert_string_equal(p.value[0], "1.2.3");
  assert_memory_equal(p.name[0], "uid}", 4);

  strcpy(path, "/api/v1/jobs/17");
  assert_int_equal(http_route_match("/api/v1/jobs/{id}", path, &p), 1);
  assert_string_equal(p.value[0], "17");
  strcpy(path, "/api/v1/jobs/17");
  assert_int_equal(http_route_match("/api/v1/jobs", path, &p), 0);
  assert_string_equal(path, "/api/v1/jobs/17");  /* unchanged when not matched */

  const char *no[] = {"/api/v1/jobs/", "/api/v1/jobs", "/api/v1/jobs/17/", "/api/v1/jobs/1/2", "/api/v1/job/1",
                      "/api/v1/jobs//"};
  for (size_t i = 0; i < sizeof no / sizeof no[0]; i++) {
    strcpy(path, no[i]);
    assert_int_equal(http_route_match("/api/v1/jobs/{id}", path, &p), 0);
  }
  /* a parameter never spans a '/': a decoded %2F makes the path another one */
  strcpy(path, "/api/v1/series/1.2/../mask");
  assert_int_equal(http_route_match("/api/v1/series/{uid}/mask", path, &p), 0);
  strcpy(path, "/api/v1/series/../mask");
  assert_int_equal(http_route_match("/api/v1/series/{uid}/mask", path, &p), 1);
  assert_string_equal(p.value[0], "..");  /* matched: the handler's uid_check refuses it */

  strcpy(path, "/a/x/b/y");
  assert_int_equal(http_route_match("/a/{one}/b/{two}", path, &p), 1);
  assert_int_equal(p.n, 2);
  assert_string_equal(p.value[0], "x");
  assert_string_equal(p.value[1], "y");
  strcpy(path, "/api/v1/health");
  assert_int_equal(http_route_match("/api/v1/health", path, &p), 1);
  assert_int_equal(p.n, 0);
}

static void range_parse(void **state)
{
  (void)state;
  int64_t a = -7, b = -7;
  assert_int_equal(http_range_parse(NULL, 100, &a, &b), HTTP_RANGE_NONE);
  assert_int_equal(http_range_parse("bytes=0-9", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 0 && b == 9);
  assert_int_equal(http_range_parse("bytes=10-", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 10 && b == 99);
  assert_int_equal(http_range_parse("bytes=-10", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 90 && b == 99);
  assert_int_equal(http_range_parse("bytes=-1000", 100, &a, &b), HTTP_RANGE_ONE);  /* whole, as 206 */
  assert_true(a == 0 && b == 99);
  assert_int_equal(http_range_parse("bytes=50-1000", 100, &a, &b), HTTP_RANGE_ONE);  /* clamped */
  assert_true(a == 50 && b == 99);
  assert_int_equal(http_range_parse("bytes=99-99", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 99 && b == 99);
  assert_int_equal(http_range_parse(" Bytes = 1-2 ", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 1 && b == 2);
  assert_int_equal(http_range_parse("bytes=0-99999999999999999999999", 100, &a, &b), HTTP_RANGE_ONE);
  assert_true(a == 0 && b == 99);
  /* unsatisfiable: 416 */
  assert_int_equal(http_range_parse("bytes=100-", 100, &a, &b), HTTP_RANGE_UNSAT);
  assert_int_equal(http_range_parse("bytes=100-200", 100, &a, &b), HTTP_RANGE_UNSAT);
  assert_int_equal(http_range_parse("bytes=-0", 100, &a, &b), HTTP_RANGE_UNSAT);
  assert_int_equal(http_range_parse("bytes=0-", 0, &a, &b), HTTP_RANGE_UNSAT);
  assert_int_equal(http_range_parse("bytes=-5", 0, &a, &b), HTTP_RANGE_UNSAT);
  assert_int_equal(http_range_parse("bytes=99999999999999999999-", 100, &a, &b), HTTP_RANGE_UNSAT);
  /* ignored (the whole is served): syntax errors, other units, several ranges */
  const char *ign[] = {"bytes=5-4", "bytes=", "bytes=-", "bytes=a-b", "bytes 0-1", "items=0-1", "bytes=0-1,5-6",
                       "bytes=1-2x", "bytes=--1", "bytes=+1-2", "", "bytes=1"};
  for (size_t i = 0; i < sizeof ign / sizeof ign[0]; i++)
    assert_int_equal(http_range_parse(ign[i], 100, &a, &b), HTTP_RANGE_NONE);
}

static void etag_match(void **state)
{
  (void)state;
  const char *e = "\"0123abcd\"";
  assert_true(http_etag_match("\"0123abcd\"", e));
  assert_true(http_etag_match("W/\"0123abcd\"", e));  /* weak comparison */
  assert_true(http_etag_match("*", e));
  assert_true(http_etag_match(" * ", e));
  assert_true(http_etag_match("\"x\", W/\"y\" ,\"0123abcd\"", e));
  assert_false(http_etag_match("\"0123abc\"", e));
  assert_false(http_etag_match("\"0123abcd", e));
  assert_false(http_etag_match("0123abcd", e));
  assert_false(http_etag_match("\"x\", \"y\"", e));
  assert_false(http_etag_match("", e));
  assert_false(http_etag_match(NULL, e));
  assert_false(http_etag_match("*, \"x\"", e));  /* "*" only alone */
  /* If-Range: strong comparison, or the exact date */
  assert_true(http_if_range_ok(NULL, e, 0));
  assert_true(http_if_range_ok("\"0123abcd\"", e, 0));
  assert_false(http_if_range_ok("W/\"0123abcd\"", e, 0));
  assert_false(http_if_range_ok("\"other\"", e, 0));
  assert_true(http_if_range_ok("Sun, 06 Nov 1994 08:49:37 GMT", e, 784111777));
  assert_false(http_if_range_ok("Sun, 06 Nov 1994 08:49:38 GMT", e, 784111777));
  assert_false(http_if_range_ok("garbage", e, 784111777));
}

static void dates(void **state)
{
  (void)state;
  char buf[64];
  http_date_format(784111777, buf, sizeof buf);
  assert_string_equal(buf, "Sun, 06 Nov 1994 08:49:37 GMT");
  http_date_format(0, buf, sizeof buf);
  assert_string_equal(buf, "Thu, 01 Jan 1970 00:00:00 GMT");
  http_date_format(1798761600, buf, sizeof buf);  /* 2027-01-01 */
  assert_string_equal(buf, "Fri, 01 Jan 2027 00:00:00 GMT");
  time_t t = 0;
  assert_int_equal(http_date_parse("Sun, 06 Nov 1994 08:49:37 GMT", &t), 0);
  assert_int_equal(t, 784111777);
  assert_int_equal(http_date_parse("Sunday, 06-Nov-94 08:49:37 GMT", &t), 0);
  assert_int_equal(t, 784111777);
  assert_int_equal(http_date_parse("Sun Nov  6 08:49:37 1994", &t), 0);
  assert_int_equal(t, 784111777);
  assert_int_equal(http_date_parse("Thu, 29 Feb 2024 23:59:59 GMT", &t), 0);
  assert_int_equal(t, 1709251199);
  /* round trip over a range of times */
  for (time_t x = 0; x < 4000000000; x += 12345677) {
    http_date_format(x, buf, sizeof buf);
    assert_int_equal(http_date_parse(buf, &t), 0);
    assert_int_equal(t, x);
  }
  const char *bad[] = {"", "Sun, 06 Nov 1994 08:49:37", "Sun, 06 Nov 1994 08:49:37 UTC", "Sun, 6 Nov 1994 08:49:37 GMT",
                       "Sun, 06 Foo 1994 08:49:37 GMT", "Sun, 06 Nov 1994 25:49:37 GMT", "Xyz, 06 Nov 1994 08:49:37 GMT",
                       "Sun, 06 Nov 1994 08:49:37 GMT junk", "Sun, 00 Nov 1994 08:49:37 GMT", "1994-11-06T08:49:37Z"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) assert_int_equal(http_date_parse(bad[i], &t), -1);
  assert_int_equal(http_date_parse(NULL, &t), -1);
}

/* ---- an in-memory index and job queue ---- */

#define UID_STABLE "1.2.3"
#define UID_RECEIVING "1.2.4"
#define UID_FAILED "1.2.5"
#define UID_ODD "1.2.6"     /* result rows with odd paths */
#define UID_LINKED "1.2.7"  /* results/1.2.7 is a symbolic link to a directory outside results/ */

static int fake_series_get(struct idx *ix, const char *uid, struct idx_series *out)
{
  (void)ix;
  if (strcmp(uid, UID_STABLE) && strcmp(uid, UID_RECEIVING) && strcmp(uid, UID_FAILED) && strcmp(uid, UID_ODD) &&
      strcmp(uid, UID_LINKED))
    return TP_ENOENT;
  memset(out, 0, sizeof *out);
  snprintf(out->series_uid, sizeof out->series_uid, "%s", uid);
  out->stable = strcmp(uid, UID_RECEIVING) != 0;
  out->instances = 20;
  snprintf(out->modality, sizeof out->modality, "CT");
  return 0;
}

static const struct idx_ops fake_idx_ops = {.name = "fake", .series_get = fake_series_get};
static struct idx fake_idx = {&fake_idx_ops};

struct fakeq {
  struct jobq base;
  pthread_mutex_t mu;
  struct jobq_job jobs[64];
  int njobs;
  struct jobq_result results[16];
  int nresults;
  struct jobq_access log[256];
  size_t nlog;
};

static struct fakeq fq;
static int kicks;

static int fq_enqueue(struct jobq *q, const char *series, const char *profile, const char *params, enum jobq_class cls,
                      double now, struct jobq_job *out, int *created)
{
  struct fakeq *f = (struct fakeq *)q;
  pthread_mutex_lock(&f->mu);
  for (int i = 0; i < f->njobs; i++) {
    struct jobq_job *j = &f->jobs[i];
    if ((j->state == JOBQ_QUEUED || j->state == JOBQ_RUNNING) && !strcmp(j->series_uid, series) &&
        !strcmp(j->profile, profile) && !strcmp(j->params, params)) {
      *out = *j;
      *created = 0;
      pthread_mutex_unlock(&f->mu);
      return 0;
    }
  }
  struct jobq_job *j = &f->jobs[f->njobs];
  memset(j, 0, sizeof *j);
  j->id = ++f->njobs;
  snprintf(j->series_uid, sizeof j->series_uid, "%s", series);
  snprintf(j->profile, sizeof j->profile, "%s", profile);
  snprintf(j->params, sizeof j->params, "%s", params);
  j->cls = cls;
  j->created_at = now;
  j->exit_status = -1;
  *out = *j;
  *created = 1;
  pthread_mutex_unlock(&f->mu);
  return 0;
}

static int fq_get(struct jobq *q, int64_t id, struct jobq_job *out)
{
  struct fakeq *f = (struct fakeq *)q;
  if (id < 1 || id > f->njobs) return TP_ENOENT;
  *out = f->jobs[id - 1];
  return 0;
}

static int fq_list(struct jobq *q, int state, const char *series, long limit, jobq_job_cb cb, void *arg)
{
  struct fakeq *f = (struct fakeq *)q;
  for (int i = f->njobs - 1; i >= 0 && limit > 0; i--) {
    if (state >= 0 && (int)f->jobs[i].state != state) continue;
    if (series && strcmp(series, f->jobs[i].series_uid)) continue;
    limit--;
    int rc = cb(arg, &f->jobs[i]);
    if (rc) return rc;
  }
  return 0;
}

static int fq_cancel(struct jobq *q, int64_t id, double now, struct jobq_job *out)
{
  struct fakeq *f = (struct fakeq *)q;
  if (id < 1 || id > f->njobs) return TP_ENOENT;
  struct jobq_job *j = &f->jobs[id - 1];
  if (j->state == JOBQ_QUEUED) { j->state = JOBQ_CANCELLED; j->finished_at = now; }
  *out = *j;
  return 0;
}

static int fq_result_get(struct jobq *q, const char *series, const char *profile, struct jobq_result *out)
{
  struct fakeq *f = (struct fakeq *)q;
  for (int i = 0; i < f->nresults; i++)
    if (!strcmp(f->results[i].series_uid, series) && !strcmp(f->results[i].profile, profile)) {
      *out = f->results[i];
      return 0;
    }
  return TP_ENOENT;
}

static int fq_results_of(struct jobq *q, const char *series, int (*cb)(void *, const struct jobq_result *), void *arg)
{
  struct fakeq *f = (struct fakeq *)q;
  for (int i = 0; i < f->nresults; i++)
    if (!strcmp(f->results[i].series_uid, series)) {
      int rc = cb(arg, &f->results[i]);
      if (rc) return rc;
    }
  return 0;
}

static int fq_log_access(struct jobq *q, const struct jobq_access *v, size_t n)
{
  struct fakeq *f = (struct fakeq *)q;
  pthread_mutex_lock(&f->mu);
  for (size_t i = 0; i < n && f->nlog < 256; i++) f->log[f->nlog++] = v[i];
  pthread_mutex_unlock(&f->mu);
  return 0;
}

static const struct jobq_ops fq_ops = {
  .name = "fake", .enqueue = fq_enqueue, .get = fq_get, .list = fq_list, .cancel = fq_cancel,
  .result_get = fq_result_get, .results_of = fq_results_of, .log_access = fq_log_access,
};

static void kick(void *arg)
{
  (void)arg;
  __atomic_add_fetch(&kicks, 1, __ATOMIC_SEQ_CST);
}

/* ---- the daemon on loopback ---- */

static char data_dir[256];
static struct cfg cfg;
static struct http_ctx ctx;
static struct http *srv;
static unsigned char mask_bytes[1000];

static void write_file(const char *rel, const void *buf, size_t n)
{
  char path[512], dir[600];
  snprintf(path, sizeof path, "%s/%s", data_dir, rel);
  snprintf(dir, sizeof dir, "mkdir -p \"$(dirname '%s')\"", path);
  assert_int_equal(system(dir), 0);
  FILE *f = fopen(path, "wb");
  assert_non_null(f);
  assert_int_equal(fwrite(buf, 1, n, f), n);
  fclose(f);
}

static void add_result(const char *series, const char *profile, const char *kind, const char *rel, int64_t size,
                       int stale)
{
  assert_true(fq.nresults < (int)(sizeof fq.results / sizeof fq.results[0]));
  struct jobq_result *r = &fq.results[fq.nresults++];
  memset(r, 0, sizeof *r);
  snprintf(r->series_uid, sizeof r->series_uid, "%s", series);
  snprintf(r->profile, sizeof r->profile, "%s", profile);
  r->job_id = 99;
  r->created_at = 1798761600.25;  /* Fri, 01 Jan 2027 00:00:00 GMT */
  r->stale = stale;
  r->nfiles = 1;
  snprintf(r->files[0].kind, sizeof r->files[0].kind, "%s", kind);
  snprintf(r->files[0].path, sizeof r->files[0].path, "%s", rel);
  r->files[0].size = size;
  snprintf(r->files[0].hash, sizeof r->files[0].hash, "00112233445566778899aabbccddeeff");
}

static int free_port(void)
{
  int s = socket(AF_INET, SOCK_STREAM, 0);
  struct sockaddr_in sa = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
  assert_int_equal(bind(s, (struct sockaddr *)&sa, sizeof sa), 0);
  socklen_t l = sizeof sa;
  getsockname(s, (struct sockaddr *)&sa, &l);
  close(s);
  return ntohs(sa.sin_port);
}

static int daemon_setup(void **state)
{
  (void)state;
  assert_int_equal(tp_test_mkdtemp(data_dir, sizeof data_dir, "http-unit"), 0);
  for (size_t i = 0; i < sizeof mask_bytes; i++) mask_bytes[i] = (unsigned char)(i * 7 + 3);
  write_file("results/" UID_STABLE "/ct-bone/mask.nii.gz", mask_bytes, sizeof mask_bytes);
  write_file("results/" UID_STABLE "/ct-organ/mask.nii.gz", mask_bytes, 10);
  write_file("outside.txt", "secret", 6);
  char p[512], t[512];
  snprintf(p, sizeof p, "%s/results/" UID_STABLE "/generic", data_dir);
  mkdir(p, 0755);
  snprintf(p, sizeof p, "%s/results/" UID_STABLE "/generic/mask.nii.gz", data_dir);
  snprintf(t, sizeof t, "%s/outside.txt", data_dir);
  assert_int_equal(symlink(t, p), 0);

  memset(&fq, 0, sizeof fq);
  fq.base.ops = &fq_ops;
  pthread_mutex_init(&fq.mu, NULL);
  add_result(UID_STABLE, "ct-bone", "mask", "results/" UID_STABLE "/ct-bone/mask.nii.gz", sizeof mask_bytes, 0);
  add_result(UID_STABLE, "ct-organ", "mask", "results/" UID_STABLE "/ct-organ/mask.nii.gz", 20, 0); /* size differs */
  add_result(UID_STABLE, "generic", "mask", "results/" UID_STABLE "/generic/mask.nii.gz", 6, 0);   /* symlink */
  add_result(UID_STABLE, "mr-brain", "mask", "results/../outside.txt", 6, 0);                   /* escapes */
  add_result(UID_RECEIVING, "ct-bone", "mask", "results/" UID_STABLE "/ct-bone/mask.nii.gz", sizeof mask_bytes, 1);
  add_result(UID_ODD, "ct-bone", "mask", "/etc/passwd", 6, 0);
  add_result(UID_ODD, "ct-organ", "mask", "results/" UID_STABLE "//ct-bone/mask.nii.gz", sizeof mask_bytes, 0);
  add_result(UID_ODD, "generic", "mask", "results/./" UID_STABLE "/ct-bone/mask.nii.gz", sizeof mask_bytes, 0);
  add_result(UID_ODD, "mr-brain", "mask", "results/" UID_STABLE "/ct-bone", 4096, 0);  /* a directory */
  struct jobq_result *two = &fq.results[fq.nresults - 1];  /* and its mesh: */
  two->files[1] = two->files[0];
  snprintf(two->files[1].kind, sizeof two->files[1].kind, "mesh");
  snprintf(two->files[1].path, sizeof two->files[1].path, "dicom/../results/x");
  two->nfiles = 2;
  write_file("elsewhere/ct-bone/mask.nii.gz", mask_bytes, sizeof mask_bytes);
  snprintf(p, sizeof p, "%s/results/" UID_LINKED, data_dir);
  snprintf(t, sizeof t, "%s/elsewhere", data_dir);
  assert_int_equal(symlink(t, p), 0);
  add_result(UID_LINKED, "ct-bone", "mask", "results/" UID_LINKED "/ct-bone/mask.nii.gz", sizeof mask_bytes, 0);
  /* a failed default job of UID_FAILED / ct-bone */
  struct jobq_job j;
  int created;
  fq_enqueue(&fq.base, UID_FAILED, "ct-bone", "{}", JOBQ_AUTO, 1798761600, &j, &created);
  fq.jobs[0].state = JOBQ_FAILED;
  fq.jobs[0].exit_status = 81;
  snprintf(fq.jobs[0].reason, sizeof fq.jobs[0].reason, "seed point outside the volume or the object");

  cfg_defaults(&cfg);
  cfg.http_auth = CFG_AUTH_NONE;  /* no token table here: tokens are server_auth's and api_auth's */
  snprintf(cfg.http_bind, sizeof cfg.http_bind, "127.0.0.1");
  snprintf(cfg.data_dir, sizeof cfg.data_dir, "%s", data_dir);
  cfg.http_port = free_port();
  ctx = (struct http_ctx){.cfg = &cfg, .idx = &fake_idx, .store = NULL, .jobq = &fq.base, .kick = kick};
  char err[256];
  assert_int_equal(http_start(&ctx, &srv, err, sizeof err), 0);
  return 0;
}

static int daemon_teardown(void **state)
{
  (void)state;
  http_stop(srv);
  return tp_test_rmtree(data_dir);
}

/* One exchange (Connection: close): *out is the whole answer (malloc'ed), returns its length. */
static size_t exchange(const char *request, size_t reqlen, char **out)
{
  int s = socket(AF_INET, SOCK_STREAM, 0);
  struct sockaddr_in sa = {.sin_family = AF_INET, .sin_port = htons((uint16_t)cfg.http_port),
                           .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
  assert_int_equal(connect(s, (struct sockaddr *)&sa, sizeof sa), 0);
  for (size_t off = 0; off < reqlen;) {
    ssize_t w = send(s, request + off, reqlen - off, MSG_NOSIGNAL);
    if (w <= 0) break;  /* the server may close early (413) */
    off += (size_t)w;
  }
  size_t n = 0, cap = 65536;
  char *buf = malloc(cap + 1);
  for (;;) {
    if (n == cap) buf = realloc(buf, (cap *= 2) + 1);
    ssize_t r = recv(s, buf + n, cap - n, 0);
    if (r <= 0) break;
    n += (size_t)r;
  }
  close(s);
  buf[n] = 0;
  *out = buf;
  return n;
}

struct answer {
  char *raw;
  size_t n;
  int status;
  const char *body;   /* into raw */
  size_t body_len;
};

static void get(struct answer *a, const char *method, const char *target, const char *headers)
{
  char req[4096];
  snprintf(req, sizeof req, "%s %s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n%s\r\n", method, target,
           headers ? headers : "");
  a->n = exchange(req, strlen(req), &a->raw);
  a->status = 0;
  sscanf(a->raw, "HTTP/1.1 %d", &a->status);
  char *e = strstr(a->raw, "\r\n\r\n");
  a->body = e ? e + 4 : a->raw + a->n;
  a->body_len = (size_t)(a->raw + a->n - a->body);
}

/* The value of a response header ("" if absent), into a static buffer. */
static const char *hdr(const struct answer *a, const char *name)
{
  static char v[512];
  v[0] = 0;
  size_t nl = strlen(name);
  for (const char *p = strstr(a->raw, "\r\n"); p && p < a->body; p = strstr(p + 2, "\r\n")) {
    if (strncasecmp(p + 2, name, nl) == 0 && p[2 + nl] == ':') {
      const char *s = p + 3 + nl;
      while (*s == ' ') s++;
      const char *end = strstr(s, "\r\n");
      snprintf(v, sizeof v, "%.*s", (int)(end - s), s);
      break;
    }
  }
  return v;
}

/* The body is {"error": {"code": code, "message": ...}}; returns the message (static). */
static const char *error_of(const struct answer *a, const char *code)
{
  static char msg[1024];
  cJSON *o = cJSON_ParseWithLength(a->body, a->body_len);
  assert_non_null(o);
  cJSON *e = cJSON_GetObjectItem(o, "error");
  assert_true(cJSON_IsObject(e));
  cJSON *c = cJSON_GetObjectItem(e, "code"), *m = cJSON_GetObjectItem(e, "message");
  assert_true(cJSON_IsString(c) && cJSON_IsString(m));
  if (code) assert_string_equal(c->valuestring, code);
  snprintf(msg, sizeof msg, "%s", m->valuestring);
  cJSON_Delete(o);
  return msg;
}

#define MASK "/api/v1/series/" UID_STABLE "/mask?profile=ct-bone"

static void file_whole_and_conditional(void **state)
{
  (void)state;
  struct answer a;
  get(&a, "GET", MASK, NULL);
  assert_int_equal(a.status, 200);
  assert_int_equal(a.body_len, sizeof mask_bytes);
  assert_memory_equal(a.body, mask_bytes, sizeof mask_bytes);
  assert_string_equal(hdr(&a, "Content-Length"), "1000");
  assert_string_equal(hdr(&a, "Content-Type"), "application/gzip");
  assert_string_equal(hdr(&a, "ETag"), "\"00112233445566778899aabbccddeeff\"");
  assert_string_equal(hdr(&a, "Last-Modified"), "Fri, 01 Jan 2027 00:00:00 GMT");
  assert_string_equal(hdr(&a, "Accept-Ranges"), "bytes");
  assert_string_equal(hdr(&a, "Content-Disposition"), "attachment; filename=\"" UID_STABLE "_ct-bone_mask.nii.gz\"");
  assert_string_equal(hdr(&a, "X-Tetrapacs-Stale"), "");
  free(a.raw);

  get(&a, "HEAD", MASK, NULL);
  assert_int_equal(a.status, 200);
  assert_int_equal(a.body_len, 0);
  assert_string_equal(hdr(&a, "ETag"), "\"00112233445566778899aabbccddeeff\"");
  free(a.raw);

  get(&a, "GET", MASK, "If-None-Match: \"zzz\", W/\"00112233445566778899aabbccddeeff\"\r\n");
  assert_int_equal(a.status, 304);
  assert_int_equal(a.body_len, 0);
  assert_string_equal(hdr(&a, "ETag"), "\"00112233445566778899aabbccddeeff\"");
  assert_string_equal(hdr(&a, "Content-Length"), "1000");  /* the 200's, never 0 (RFC 9110 8.6) */
  free(a.raw);
  get(&a, "GET", MASK, "If-None-Match: *\r\n");
  assert_int_equal(a.status, 304);
  free(a.raw);
  /* If-None-Match that does not match wins over a matching If-Modified-Since */
  get(&a, "GET", MASK, "If-None-Match: \"zzz\"\r\nIf-Modified-Since: Fri, 01 Jan 2027 00:00:00 GMT\r\n");
  assert_int_equal(a.status, 200);
  free(a.raw);
  get(&a, "GET", MASK, "If-Modified-Since: Fri, 01 Jan 2027 00:00:00 GMT\r\n");
  assert_int_equal(a.status, 304);
  free(a.raw);
  get(&a, "GET", MASK, "If-Modified-Since: Thu, 31 Dec 2026 23:59:59 GMT\r\n");
  assert_int_equal(a.status, 200);
  free(a.raw);
}

static void file_ranges(void **state)
{
  (void)state;
  struct answer a;
  get(&a, "GET", MASK, "Range: bytes=10-19\r\n");
  assert_int_equal(a.status, 206);
  assert_string_equal(hdr(&a, "Content-Range"), "bytes 10-19/1000");
  assert_string_equal(hdr(&a, "Content-Length"), "10");
  assert_int_equal(a.body_len, 10);
  assert_memory_equal(a.body, mask_bytes + 10, 10);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=-3\r\n");
  assert_int_equal(a.status, 206);
  assert_string_equal(hdr(&a, "Content-Range"), "bytes 997-999/1000");
  assert_memory_equal(a.body, mask_bytes + 997, 3);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=990-\r\n");
  assert_int_equal(a.status, 206);
  assert_int_equal(a.body_len, 10);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=1000-\r\n");
  assert_int_equal(a.status, 416);
  assert_string_equal(hdr(&a, "Content-Range"), "bytes */1000");
  error_of(&a, "range_not_satisfiable");
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=0-1,5-6\r\n");  /* several: the whole */
  assert_int_equal(a.status, 200);
  assert_int_equal(a.body_len, 1000);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=0-1\r\nIf-Range: \"00112233445566778899aabbccddeeff\"\r\n");
  assert_int_equal(a.status, 206);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=0-1\r\nIf-Range: \"changed\"\r\n");
  assert_int_equal(a.status, 200);
  assert_int_equal(a.body_len, 1000);
  free(a.raw);
  get(&a, "GET", MASK, "Range: bytes=0-1\r\nIf-Range: Fri, 01 Jan 2027 00:00:00 GMT\r\n");
  assert_int_equal(a.status, 206);
  free(a.raw);
}

static void file_refusals(void **state)
{
  (void)state;
  struct answer a;
  /* the file on disk has another size than the row: being replaced */
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mask?profile=ct-organ", NULL);
  assert_int_equal(a.status, 503);
  assert_string_equal(hdr(&a, "Retry-After"), "1");
  error_of(&a, "result_replaced");
  free(a.raw);
  /* a symbolic link below results/ */
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mask?profile=generic", NULL);
  assert_int_not_equal(a.status, 200);
  assert_null(strstr(a.body, "secret"));
  free(a.raw);
  /* a row naming a path outside results/ */
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mask?profile=mr-brain", NULL);
  assert_int_equal(a.status, 500);
  assert_null(strstr(a.body, "secret"));
  error_of(&a, "unsafe_path");
  free(a.raw);
  /* rows naming odd paths: never served */
  const char *odd[] = {"/api/v1/series/" UID_ODD "/mask?profile=ct-bone", "/api/v1/series/" UID_ODD "/mask?profile=ct-organ",
                       "/api/v1/series/" UID_ODD "/mask?profile=generic", "/api/v1/series/" UID_ODD "/mask?profile=mr-brain",
                       "/api/v1/series/" UID_ODD "/mesh?profile=mr-brain", "/api/v1/series/" UID_LINKED "/mask?profile=ct-bone"};
  for (size_t i = 0; i < sizeof odd / sizeof odd[0]; i++) {
    get(&a, "GET", odd[i], NULL);
    assert_true(a.status == 500 || a.status == 503);
    assert_null(strstr(a.body, "root:"));
    error_of(&a, NULL);
    free(a.raw);
  }
  /* traversal in the URL */
  const char *urls[] = {"/api/v1/series/%2e%2e/mask?profile=ct-bone", "/api/v1/series/..%2F..%2Foutside.txt/mask?profile=ct-bone",
                        "/api/v1/series/1.2.3%2F..%2F..%2F/mask?profile=ct-bone", "/api/v1/series/../../outside.txt",
                        "/api/v1/series/1.2.3/mask/../../../outside.txt?profile=ct-bone",
                        "/api/v1/series/1.2.3%00/mask?profile=ct-bone"};
  for (size_t i = 0; i < sizeof urls / sizeof urls[0]; i++) {
    get(&a, "GET", urls[i], NULL);
    assert_true(a.status == 400 || a.status == 404);
    error_of(&a, NULL);
    free(a.raw);
  }
  /* a stale result is served, flagged */
  get(&a, "GET", "/api/v1/series/" UID_RECEIVING "/mask?profile=ct-bone", NULL);
  assert_int_equal(a.status, 200);
  assert_string_equal(hdr(&a, "X-Tetrapacs-Stale"), "1");
  free(a.raw);
}

static void errors_and_jobs(void **state)
{
  (void)state;
  struct answer a;
  get(&a, "GET", "/api/v1/nothing", NULL);
  assert_int_equal(a.status, 404);
  error_of(&a, "not_found");
  free(a.raw);
  get(&a, "PUT", "/api/v1/jobs/3", NULL);
  assert_int_equal(a.status, 405);
  assert_string_equal(hdr(&a, "Allow"), "GET, HEAD, DELETE");
  error_of(&a, "method_not_allowed");
  free(a.raw);
  get(&a, "GET", "/api/v1/series/1.2.x/mask?profile=ct-bone", NULL);
  assert_int_equal(a.status, 400);
  error_of(&a, "invalid_uid");
  free(a.raw);
  get(&a, "GET", "/api/v1/series/9.9/mask?profile=ct-bone", NULL);
  assert_int_equal(a.status, 404);
  error_of(&a, "unknown_series");
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mask", NULL);
  assert_int_equal(a.status, 400);
  error_of(&a, "missing_profile");
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mask?profile=ct-heart", NULL);
  assert_int_equal(a.status, 400);
  error_of(&a, "unknown_profile");
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mesh?profile=ct-organ", NULL);  /* needs its seed */
  assert_int_equal(a.status, 400);
  assert_non_null(strstr(error_of(&a, "params_required"), "seed_mm"));
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_FAILED "/mesh?profile=ct-bone", NULL);
  assert_int_equal(a.status, 422);
  assert_string_equal(hdr(&a, "Location"), "/api/v1/jobs/1");
  assert_non_null(strstr(error_of(&a, "job_failed"), "seed point outside"));
  free(a.raw);

  /* not computed: 202, the job created once, then joined; the pool kicked */
  int k0 = __atomic_load_n(&kicks, __ATOMIC_SEQ_CST);
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mesh?profile=ct-bone", NULL);
  assert_int_equal(a.status, 202);
  assert_string_equal(hdr(&a, "Retry-After"), "5");
  char loc[64];
  snprintf(loc, sizeof loc, "%s", hdr(&a, "Location"));
  assert_string_equal(loc, "/api/v1/jobs/2");
  assert_non_null(strstr(a.body, "\"joined\":false"));
  assert_non_null(strstr(a.body, "\"class\":\"on-demand\""));
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_STABLE "/mesh?profile=ct-bone", NULL);
  assert_int_equal(a.status, 202);
  assert_string_equal(hdr(&a, "Location"), loc);
  assert_non_null(strstr(a.body, "\"joined\":true"));
  free(a.raw);
  assert_true(__atomic_load_n(&kicks, __ATOMIC_SEQ_CST) >= k0 + 2);

  get(&a, "GET", loc, NULL);
  assert_int_equal(a.status, 200);
  assert_non_null(strstr(a.body, "\"state\":\"queued\""));
  free(a.raw);
  get(&a, "GET", "/api/v1/jobs/999", NULL);
  assert_int_equal(a.status, 404);
  free(a.raw);
  get(&a, "GET", "/api/v1/jobs/x1", NULL);
  assert_int_equal(a.status, 400);
  error_of(&a, "invalid_id");
  free(a.raw);
  get(&a, "GET", "/api/v1/jobs?state=bogus", NULL);
  assert_int_equal(a.status, 400);
  free(a.raw);
  get(&a, "GET", "/api/v1/jobs?state=queued&series=" UID_STABLE, NULL);
  assert_int_equal(a.status, 200);
  assert_non_null(strstr(a.body, "\"id\":2"));
  free(a.raw);
  get(&a, "DELETE", loc, NULL);
  assert_int_equal(a.status, 200);
  assert_non_null(strstr(a.body, "\"state\":\"cancelled\""));
  free(a.raw);

  get(&a, "GET", "/api/v1/series/" UID_STABLE "/results", NULL);
  assert_int_equal(a.status, 200);
  assert_non_null(strstr(a.body, "\"profile\":\"ct-bone\",\"state\":\"done\""));
  assert_non_null(strstr(a.body, "\"url\":\"/api/v1/series/" UID_STABLE "/mask?profile=ct-bone\""));
  free(a.raw);
  get(&a, "GET", "/api/v1/series/" UID_FAILED "/results", NULL);
  assert_int_equal(a.status, 200);
  assert_non_null(strstr(a.body, "\"state\":\"failed\",\"reason\":\"seed point outside"));
  free(a.raw);
  /* a GET while the series is receiving queues its job (it starts once the series is stable) */
  get(&a, "GET", "/api/v1/series/" UID_RECEIVING "/mesh?profile=ct-bone", NULL);
  assert_int_equal(a.status, 202);
  assert_string_equal(hdr(&a, "Location"), "/api/v1/jobs/3");
  free(a.raw);
}

static void bodies(void **state)
{
  (void)state;
  struct answer a;
  char req[2048];
  /* invalid JSON: 400 with the position */
  const char *bad = "{\"profile\": \"ct-bone\",, }";
  snprintf(req, sizeof req, "POST /api/v1/series/" UID_STABLE "/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
           "Content-Type: application/json\r\nContent-Length: %zu\r\n\r\n%s", strlen(bad), bad);
  a.n = exchange(req, strlen(req), &a.raw);
  sscanf(a.raw, "HTTP/1.1 %d", &a.status);
  a.body = strstr(a.raw, "\r\n\r\n") + 4;
  a.body_len = a.n - (size_t)(a.body - a.raw);
  assert_int_equal(a.status, 400);
  const char *m = error_of(&a, "invalid_json");
  assert_non_null(strstr(m, "at byte 23"));  /* where cJSON stopped: after the second ',' */
  free(a.raw);

  /* announced over 1 MiB: 413 before the body */
  snprintf(req, sizeof req, "POST /api/v1/series/" UID_STABLE "/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
           "Content-Length: %d\r\n\r\n", HTTP_BODY_MAX + 1);
  a.n = exchange(req, strlen(req), &a.raw);
  sscanf(a.raw, "HTTP/1.1 %d", &a.status);
  assert_int_equal(a.status, 413);
  free(a.raw);

  /* chunked, growing over 1 MiB: 413 at its end */
  size_t big = HTTP_BODY_MAX + 100000;
  char *chunked = malloc(big + 4096);
  int n = snprintf(chunked, 4096, "POST /api/v1/series/" UID_STABLE "/jobs HTTP/1.1\r\nHost: x\r\nConnection: close\r\n"
                   "Transfer-Encoding: chunked\r\n\r\n%zx\r\n", big);
  memset(chunked + n, ' ', big);
  memcpy(chunked + n + big, "\r\n0\r\n\r\n", 7);
  a.n = exchange(chunked, (size_t)n + big + 7, &a.raw);
  free(chunked);
  sscanf(a.raw, "HTTP/1.1 %d", &a.status);
  assert_int_equal(a.status, 413);
  free(a.raw);
}

static void access_log(void **state)
{
  (void)state;
  /* the flusher writes within a second; after http_stop (teardown) everything is written */
  size_t before = 0;
  for (int i = 0; i < 30 && before == 0; i++) {
    pthread_mutex_lock(&fq.mu);
    before = fq.nlog;
    pthread_mutex_unlock(&fq.mu);
    if (!before) usleep(100000);
  }
  assert_true(before > 0);
  int found = 0;
  pthread_mutex_lock(&fq.mu);
  for (size_t i = 0; i < fq.nlog; i++) {
    const struct jobq_access *r = &fq.log[i];
    assert_string_equal(r->requester, "127.0.0.1");
    assert_true(r->latency_ms >= 0);
    if (!strcmp(r->route, "mask") && !strcmp(r->series_uid, UID_STABLE) && !strcmp(r->profile, "ct-bone") &&
        r->status == 206 && r->bytes == 10)
      found = 1;
  }
  pthread_mutex_unlock(&fq.mu);
  assert_true(found);
}

/* alog alone: rows arrive in batches, all of them by alog_stop. */
static void alog_batches(void **state)
{
  (void)state;
  struct fakeq q;
  memset(&q, 0, sizeof q);
  q.base.ops = &fq_ops;
  pthread_mutex_init(&q.mu, NULL);
  struct alog *a;
  assert_int_equal(alog_start(&q.base, &a), 0);
  struct jobq_access r;
  memset(&r, 0, sizeof r);
  snprintf(r.route, sizeof r.route, "mesh");
  for (int i = 0; i < 200; i++) { r.status = i; alog_add(a, &r); }
  alog_stop(a);
  assert_int_equal(q.nlog, 200);
  assert_int_equal(q.log[199].status, 199);
  alog_add(NULL, &r);
  alog_stop(NULL);
}

int main(void)
{
  /* one group (the runner counts its one summary line); the daemon is up for all of them */
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(route_match),
    cmocka_unit_test(range_parse),
    cmocka_unit_test(etag_match),
    cmocka_unit_test(dates),
    cmocka_unit_test(alog_batches),
    cmocka_unit_test(file_whole_and_conditional),
    cmocka_unit_test(file_ranges),
    cmocka_unit_test(file_refusals),
    cmocka_unit_test(errors_and_jobs),
    cmocka_unit_test(bodies),
    cmocka_unit_test(access_log),
  };
  return cmocka_run_group_tests(tests, daemon_setup, daemon_teardown);
}
