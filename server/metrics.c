/* metrics: the families, their lock-free series and the text exposition (see metrics.h).
 *
 * DESIGN. Each family owns a static array of METRICS_SERIES_MAX series and an atomic count n of
 * those published. A series' label values are written once, under the family's mutex, before
 * n is raised with release order; readers load n with acquire order and scan s[0..n), so a
 * published series is always seen whole and an update never locks once its label set exists.
 * Values are C11 atomics: counters and gauges one int64 (fetch_add, relaxed: no other memory is
 * ordered by them), a histogram one count per bucket (not cumulative: one increment per
 * observation) and its sum a double updated by compare-and-swap. The rendering sums the buckets
 * itself, so a scrape that races updates still shows cumulative buckets that never decrease and a
 * _count equal to the +Inf bucket; only _sum may run one observation ahead or behind.
 *
 * Label values are cut to METRICS_VALUE_MAX - 1 bytes at a UTF-8 character boundary, and the
 * method label of the HTTP families is folded to the known methods (a client may send any token
 * as a method: it must not create series). */
#include "metrics.h"

#include "tp_err.h"

#include <inttypes.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define BUCKETS_MAX 16

struct series {
  char label[METRICS_LABELS_MAX][METRICS_VALUE_MAX];
  _Atomic int64_t value;                    /* counter, gauge */
  _Atomic uint64_t bucket[BUCKETS_MAX + 1]; /* histogram: observations in (bound[i-1], bound[i]]; last: above all */
  _Atomic double sum;
};

enum kind { COUNTER, GAUGE, HISTOGRAM };

struct family {
  const char *name;
  const char *help;
  enum kind kind;
  int nlabels;
  const char *label[METRICS_LABELS_MAX];
  const double *bound;                      /* histogram bucket upper bounds, ascending */
  int nbounds;
  const char *const *preset;                /* label sets shown at 0 from the start: nlabels values each, NULL-ended */
  pthread_mutex_t mu;                       /* appending a series */
  _Atomic int n;                            /* series published */
  struct series s[METRICS_SERIES_MAX];
};

/* seconds: the store path is milliseconds, HTTP sub-millisecond to a file download, a job tens of seconds */
static const double store_bounds[] = {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
static const double http_bounds[] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
static const double job_bounds[] = {1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1200, 1800, 3600};
#define NB(a) (int)(sizeof a / sizeof a[0])

static const char *const instance_presets[] = {"stored", "duplicate", "refused", NULL};
static const char *const served_presets[] = {"mask", "ready", "mask", "queued", "mask", "failed",
                                             "mesh", "ready", "mesh", "queued", "mesh", "failed", NULL};

static struct family fam[METRICS_NFAMILIES] = {
  [METRICS_INSTANCES] = {"tetrapacs_instances_stored_total",
                         "DICOM instances answered by the C-STORE SCP, by outcome (stored: new or replacing; "
                         "duplicate: identical or kept; refused: a failure status)",
                         COUNTER, 1, {"outcome"}, NULL, 0, instance_presets, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_ASSOC_ACTIVE] = {"tetrapacs_associations_active", "DICOM associations open now", GAUGE, 0, {0}, NULL, 0,
                            NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_ASSOC_TOTAL] = {"tetrapacs_associations_total", "DICOM associations accepted", COUNTER, 0, {0}, NULL, 0,
                           NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_ASSOC_REJECTED] = {"tetrapacs_associations_rejected_total", "DICOM association requests rejected, by reason",
                              COUNTER, 1, {"reason"}, NULL, 0, NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_STORE_SECONDS] = {"tetrapacs_store_seconds",
                             "Seconds from a received dataset to its durable Success (file and index row on disk)",
                             HISTOGRAM, 0, {0}, store_bounds, NB(store_bounds), NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_JOBS] = {"tetrapacs_jobs", "Jobs in the queue by state, read at scrape time", GAUGE, 1, {"state"}, NULL, 0,
                    NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_JOB_SECONDS] = {"tetrapacs_job_seconds", "Seconds of one worker run, by profile and how it ended",
                           HISTOGRAM, 2, {"profile", "outcome"}, job_bounds, NB(job_bounds), NULL,
                           PTHREAD_MUTEX_INITIALIZER},
  [METRICS_HTTP_REQUESTS] = {"tetrapacs_http_requests_total", "HTTP requests answered, by method, route and status",
                             COUNTER, 3, {"method", "route", "status"}, NULL, 0, NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_HTTP_SECONDS] = {"tetrapacs_http_request_seconds",
                            "Seconds from a request's headers to its completion, by method and route", HISTOGRAM, 2,
                            {"method", "route"}, http_bounds, NB(http_bounds), NULL, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_RESULTS_SERVED] = {"tetrapacs_results_served_total",
                              "Mask and mesh GETs by result kind and outcome (ready: the file was served; queued: "
                              "202, a job is queued or running; failed: 422, the last job failed)",
                              COUNTER, 2, {"kind", "outcome"}, NULL, 0, served_presets, PTHREAD_MUTEX_INITIALIZER},
  [METRICS_DROPPED] = {"tetrapacs_metrics_dropped_total",
                       "Metric updates dropped because their family had no room for another label set", COUNTER, 0,
                       {0}, NULL, 0, NULL, PTHREAD_MUTEX_INITIALIZER},
};

/* The length of v kept as a label value: at most METRICS_VALUE_MAX - 1 bytes, not splitting a
 * UTF-8 sequence. */
static size_t cut_len(const char *v)
{
  size_t n = strnlen(v, METRICS_VALUE_MAX);
  if (n < METRICS_VALUE_MAX) return n;
  n = METRICS_VALUE_MAX - 1;
  while (n > 0 && ((unsigned char)v[n] & 0xC0) == 0x80) n--;
  return n;
}

static int same_labels(const struct family *f, const struct series *s, const char *const v[])
{
  for (int i = 0; i < f->nlabels; i++) {
    size_t n = cut_len(v[i]);
    if (memcmp(s->label[i], v[i], n) != 0 || s->label[i][n]) return 0;
  }
  return 1;
}

/* The series of label values v (nlabels of them, none NULL), appended if new; NULL if full. */
static struct series *find(struct family *f, const char *const v[])
{
  int n = atomic_load_explicit(&f->n, memory_order_acquire);
  for (int i = 0; i < n; i++)
    if (same_labels(f, &f->s[i], v)) return &f->s[i];
  pthread_mutex_lock(&f->mu);
  int m = atomic_load_explicit(&f->n, memory_order_relaxed);
  struct series *s = NULL;
  for (int i = n; i < m && !s; i++)  /* appended since the scan above */
    if (same_labels(f, &f->s[i], v)) s = &f->s[i];
  if (!s && m < METRICS_SERIES_MAX) {
    s = &f->s[m];
    for (int i = 0; i < f->nlabels; i++) {
      size_t k = cut_len(v[i]);
      memcpy(s->label[i], v[i], k);
      s->label[i][k] = 0;
    }
    atomic_store_explicit(&f->n, m + 1, memory_order_release);
  }
  pthread_mutex_unlock(&f->mu);
  if (!s && f != &fam[METRICS_DROPPED]) metrics_inc(METRICS_DROPPED, NULL, NULL, NULL);
  return s;
}

static struct series *series_of(enum metrics_id id, const char *l1, const char *l2, const char *l3)
{
  if ((unsigned)id >= METRICS_NFAMILIES) return NULL;
  const char *v[METRICS_LABELS_MAX] = {l1 ? l1 : "", l2 ? l2 : "", l3 ? l3 : ""};
  return find(&fam[id], v);
}

void metrics_add(enum metrics_id id, int64_t v, const char *l1, const char *l2, const char *l3)
{
  if ((unsigned)id >= METRICS_NFAMILIES || fam[id].kind == HISTOGRAM) return;
  if (fam[id].kind == COUNTER && v < 0) return;
  struct series *s = series_of(id, l1, l2, l3);
  if (s) atomic_fetch_add_explicit(&s->value, v, memory_order_relaxed);
}

void metrics_inc(enum metrics_id id, const char *l1, const char *l2, const char *l3) { metrics_add(id, 1, l1, l2, l3); }

void metrics_set(enum metrics_id id, int64_t v, const char *l1, const char *l2, const char *l3)
{
  if ((unsigned)id >= METRICS_NFAMILIES || fam[id].kind != GAUGE) return;
  struct series *s = series_of(id, l1, l2, l3);
  if (s) atomic_store_explicit(&s->value, v, memory_order_relaxed);
}

void metrics_observe(enum metrics_id id, double v, const char *l1, const char *l2, const char *l3)
{
  if ((unsigned)id >= METRICS_NFAMILIES || fam[id].kind != HISTOGRAM || isnan(v)) return;
  const struct family *f = &fam[id];
  struct series *s = series_of(id, l1, l2, l3);
  if (!s) return;
  int b = 0;
  while (b < f->nbounds && v > f->bound[b]) b++;
  atomic_fetch_add_explicit(&s->bucket[b], 1, memory_order_relaxed);
  double old = atomic_load_explicit(&s->sum, memory_order_relaxed);
  while (!atomic_compare_exchange_weak_explicit(&s->sum, &old, old + v, memory_order_relaxed, memory_order_relaxed)) {
  }
}

/* ---- typed hooks ---- */

void metrics_instance(const char *outcome) { metrics_inc(METRICS_INSTANCES, outcome, NULL, NULL); }
void metrics_store_seconds(double s) { metrics_observe(METRICS_STORE_SECONDS, s, NULL, NULL, NULL); }

void metrics_assoc_opened(void)
{
  metrics_add(METRICS_ASSOC_ACTIVE, 1, NULL, NULL, NULL);
  metrics_inc(METRICS_ASSOC_TOTAL, NULL, NULL, NULL);
}

void metrics_assoc_closed(void) { metrics_add(METRICS_ASSOC_ACTIVE, -1, NULL, NULL, NULL); }
void metrics_assoc_rejected(const char *reason) { metrics_inc(METRICS_ASSOC_REJECTED, reason, NULL, NULL); }

void metrics_job_seconds(const char *profile, const char *outcome, double s)
{
  metrics_observe(METRICS_JOB_SECONDS, s, profile, outcome, NULL);
}

static const char *known_method(const char *m)
{
  static const char *const known[] = {"GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "OPTIONS", NULL};
  for (int i = 0; m && known[i]; i++)
    if (strcmp(m, known[i]) == 0) return known[i];
  return "other";
}

void metrics_http(const char *method, const char *route, unsigned status, double s)
{
  char st[12];
  snprintf(st, sizeof st, "%u", status);
  method = known_method(method);
  metrics_inc(METRICS_HTTP_REQUESTS, method, route, st);
  metrics_observe(METRICS_HTTP_SECONDS, s, method, route, NULL);
}

void metrics_result_served(const char *kind, const char *outcome)
{
  metrics_inc(METRICS_RESULTS_SERVED, kind, outcome, NULL);
}

/* ---- rendering ---- */

size_t metrics_escape(const char *v, char *buf, size_t n)
{
  size_t k = 0;
  if (!n) return 0;
  for (; *v; v++) {
    const char *rep = *v == '\\' ? "\\\\" : *v == '"' ? "\\\"" : *v == '\n' ? "\\n" : NULL;
    size_t need = rep ? 2 : 1;
    if (k + need >= n) break;
    if (rep) { memcpy(buf + k, rep, 2); k += 2; }
    else buf[k++] = *v;
  }
  if (*v) {
    /* cut: a UTF-8 sequence left incomplete at the end goes whole */
    size_t j = k;
    while (j > 0 && ((unsigned char)buf[j - 1] & 0xC0) == 0x80) j--;
    if (j > 0 && ((unsigned char)buf[j - 1] & 0xC0) == 0xC0) {
      unsigned char lead = (unsigned char)buf[j - 1];
      size_t need = lead >= 0xF0 ? 4 : lead >= 0xE0 ? 3 : 2;
      if (k - (j - 1) < need) k = j - 1;
    }
  }
  buf[k] = 0;
  return k;
}

struct out { char *p; size_t len, cap; int oom; };

static void put(struct out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void put(struct out *o, const char *fmt, ...)
{
  if (o->oom) return;
  for (;;) {
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(o->p + o->len, o->cap - o->len, fmt, ap);
    va_end(ap);
    if (n < 0) { o->oom = 1; return; }
    if ((size_t)n < o->cap - o->len) { o->len += (size_t)n; return; }
    size_t cap = o->cap * 2;
    while (cap < o->len + (size_t)n + 1) cap *= 2;
    char *p = realloc(o->p, cap);
    if (!p) { o->oom = 1; return; }
    o->p = p;
    o->cap = cap;
  }
}

/* The series' labels as `a="x",b="y"` (no braces), with an extra `le` if given. */
static void put_labels(struct out *o, const struct family *f, const struct series *s, const char *le)
{
  char esc[METRICS_VALUE_MAX * 2 + 1];
  int any = 0;
  for (int i = 0; i < f->nlabels; i++) {
    metrics_escape(s->label[i], esc, sizeof esc);
    put(o, "%s%s=\"%s\"", any ? "," : "", f->label[i], esc);
    any = 1;
  }
  if (le) put(o, "%sle=\"%s\"", any ? "," : "", le);
}

static void put_sample(struct out *o, const struct family *f, const struct series *s, const char *suffix,
                       const char *le, const char *value)
{
  int braces = f->nlabels > 0 || le;
  put(o, "%s%s%s", f->name, suffix, braces ? "{" : "");
  put_labels(o, f, s, le);
  put(o, "%s %s\n", braces ? "}" : "", value);
}

static void render_family(struct out *o, struct family *f)
{
  static const char *const type_name[] = {"counter", "gauge", "histogram"};
  put(o, "# HELP %s %s\n# TYPE %s %s\n", f->name, f->help, f->name, type_name[f->kind]);
  if (f->nlabels == 0) {
    const char *none[METRICS_LABELS_MAX] = {"", "", ""};
    find(f, none);  /* a family without labels shows its one series from the start */
  }
  for (const char *const *p = f->preset; p && *p; p += f->nlabels) find(f, p);
  int n = atomic_load_explicit(&f->n, memory_order_acquire);
  char v[64];
  for (int i = 0; i < n; i++) {
    struct series *s = &f->s[i];
    if (f->kind != HISTOGRAM) {
      snprintf(v, sizeof v, "%" PRId64, atomic_load_explicit(&s->value, memory_order_relaxed));
      put_sample(o, f, s, "", NULL, v);
      continue;
    }
    uint64_t acc = 0;
    char le[32];
    for (int b = 0; b <= f->nbounds; b++) {
      acc += atomic_load_explicit(&s->bucket[b], memory_order_relaxed);
      if (b < f->nbounds) snprintf(le, sizeof le, "%g", f->bound[b]);
      else snprintf(le, sizeof le, "+Inf");
      snprintf(v, sizeof v, "%" PRIu64, acc);
      put_sample(o, f, s, "_bucket", le, v);
    }
    snprintf(v, sizeof v, "%.17g", atomic_load_explicit(&s->sum, memory_order_relaxed));
    put_sample(o, f, s, "_sum", NULL, v);
    snprintf(v, sizeof v, "%" PRIu64, acc);
    put_sample(o, f, s, "_count", NULL, v);
  }
}

int metrics_render(char **out, size_t *len)
{
  struct out o = {malloc(16384), 0, 16384, 0};
  *out = NULL;
  *len = 0;
  if (!o.p) return TP_ENOMEM;
  o.p[0] = 0;
  for (int i = 0; i < METRICS_NFAMILIES; i++) render_family(&o, &fam[i]);
  if (o.oom) {
    free(o.p);
    return TP_ENOMEM;
  }
  *out = o.p;
  *len = o.len;
  return 0;
}

void metrics_reset(void)
{
  for (int i = 0; i < METRICS_NFAMILIES; i++) {
    struct family *f = &fam[i];
    pthread_mutex_lock(&f->mu);
    atomic_store(&f->n, 0);
    memset(f->s, 0, sizeof f->s);
    pthread_mutex_unlock(&f->mu);
  }
}
