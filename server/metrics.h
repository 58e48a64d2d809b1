/* metrics: tetrapacsd's process-wide counters, gauges and histograms, rendered in the Prometheus
 * text exposition format 0.0.4 (GET /api/v1/metrics, server/api_metrics.c).
 *
 * The families are a fixed table in metrics.c (name, help, type, label names, bucket bounds);
 * callers name one by enum metrics_id and give its label values in order (unused ones NULL).
 * An update is a few atomic operations on the series of those label values, no lock: the series
 * of a family are an append-only array published by an atomic count, found by a linear scan;
 * only the first update of a new label set takes the family's mutex to append it. A family holds
 * at most METRICS_SERIES_MAX label sets; updates for more are dropped and counted in
 * tetrapacs_metrics_dropped_total (label values here come from bounded sets: routes, statuses,
 * profiles, outcomes).
 *
 * Thread-safe everywhere; nothing to start or stop (static storage). */
#ifndef METRICS_H
#define METRICS_H

#include <stddef.h>
#include <stdint.h>

#define METRICS_SERIES_MAX 256   /* label sets per family */
#define METRICS_LABELS_MAX 3     /* labels per family */
#define METRICS_VALUE_MAX 96     /* bytes of one label value, NUL included (longer: cut) */

enum metrics_id {
  METRICS_INSTANCES,          /* counter {outcome="stored|duplicate|refused"} */
  METRICS_ASSOC_ACTIVE,       /* gauge */
  METRICS_ASSOC_TOTAL,        /* counter: associations accepted */
  METRICS_ASSOC_REJECTED,     /* counter {reason} */
  METRICS_STORE_SECONDS,      /* histogram: dataset received -> durable Success */
  METRICS_JOBS,               /* gauge {state}: set at scrape time from the job queue */
  METRICS_JOB_SECONDS,        /* histogram {profile, outcome}: one worker run */
  METRICS_HTTP_REQUESTS,      /* counter {method, route, status} */
  METRICS_HTTP_SECONDS,       /* histogram {method, route} */
  METRICS_RESULTS_SERVED,     /* counter {kind, outcome="ready|queued|failed"} */
  METRICS_DROPPED,            /* counter: updates dropped, their family full */
  METRICS_NFAMILIES
};

/* Adds v to a counter or gauge (a counter takes v >= 0 only; others are ignored). */
void metrics_add(enum metrics_id id, int64_t v, const char *l1, const char *l2, const char *l3);
/* metrics_add(id, 1, ...). */
void metrics_inc(enum metrics_id id, const char *l1, const char *l2, const char *l3);
/* Sets a gauge. */
void metrics_set(enum metrics_id id, int64_t v, const char *l1, const char *l2, const char *l3);
/* One observation of a histogram (seconds for the *_SECONDS families); NaN is ignored. */
void metrics_observe(enum metrics_id id, double v, const char *l1, const char *l2, const char *l3);

/* Typed hooks, one line at each call site. */
void metrics_instance(const char *outcome);           /* "stored", "duplicate", "refused" */
void metrics_store_seconds(double s);
void metrics_assoc_opened(void);                     /* accepted: active +1, total +1 */
void metrics_assoc_closed(void);                     /* active -1 */
void metrics_assoc_rejected(const char *reason);     /* "called_ae", "caller", "limit", ... */
void metrics_job_seconds(const char *profile, const char *outcome, double s);
void metrics_http(const char *method, const char *route, unsigned status, double s);
void metrics_result_served(const char *kind, const char *outcome);

/* The whole exposition (every family with its # HELP and # TYPE, even without series yet): 0 and
 * *out (malloc'ed, NUL-terminated, freed by the caller) with *len its length, or TP_ENOMEM. */
int metrics_render(char **out, size_t *len);

/* Escapes a label value for the text format (backslash, double quote and newline as \\, \" and
 * \n) into buf (n bytes, NUL-terminated; cut at a character boundary if short). Returns the
 * length written. */
size_t metrics_escape(const char *value, char *buf, size_t n);

/* Zeroes every family (tests only: not safe against concurrent updates). */
void metrics_reset(void);

#endif
