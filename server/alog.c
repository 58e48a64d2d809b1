/* alog: the access log's queue and flusher thread (see alog.h).
 *
 * DESIGN: two arrays swap: request threads append to `pending` under the mutex; the flusher
 * takes the whole array (swapping in an empty one) and writes it without the lock, so that a
 * slow commit never holds a request thread. The flusher wakes on a 1 s timed wait, or when an
 * append reaches ALOG_BATCH rows. */
#include "alog.h"

#include "log.h"
#include "tp_err.h"

#include <errno.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

struct alog {
  struct jobq *q;              /* borrowed */
  pthread_t thread;
  pthread_mutex_t mu;
  pthread_cond_t cv;           /* a full batch or stop */
  struct jobq_access *pending; /* rows waiting (mu) */
  size_t n, cap;
  int stop;                    /* alog_stop called (mu) */
  size_t written, dropped;     /* (mu) */
};

static void write_rows(struct alog *a, struct jobq_access *v, size_t n)
{
  for (size_t i = 0; i < n; i += ALOG_BATCH) {
    size_t k = n - i < ALOG_BATCH ? n - i : ALOG_BATCH;
    int rc = jobq_log_access(a->q, v + i, k);
    pthread_mutex_lock(&a->mu);
    if (rc == 0) a->written += k;
    else a->dropped += k;
    pthread_mutex_unlock(&a->mu);
    if (rc) log_warn("http", "access log write failed rows=%zu error=%s", k, tp_strerror(rc));
  }
}

static void *flusher(void *arg)
{
  struct alog *a = arg;
  size_t dropped_told = 0;
  pthread_mutex_lock(&a->mu);
  for (;;) {
    if (!a->stop && a->n < ALOG_BATCH) {
      struct timespec ts;
      clock_gettime(CLOCK_REALTIME, &ts);
      ts.tv_sec += 1;
      while (!a->stop && a->n < ALOG_BATCH) {
        if (pthread_cond_timedwait(&a->cv, &a->mu, &ts) == ETIMEDOUT) break;
      }
    }
    struct jobq_access *v = a->pending;
    size_t n = a->n;
    int stop = a->stop;
    a->pending = NULL;
    a->n = a->cap = 0;
    size_t dropped = a->dropped;
    pthread_mutex_unlock(&a->mu);
    if (n) write_rows(a, v, n);
    free(v);
    if (dropped > dropped_told) {
      log_warn("http", "access log rows dropped total=%zu", dropped);
      dropped_told = dropped;
    }
    pthread_mutex_lock(&a->mu);
    if (stop && a->n == 0) break;
  }
  pthread_mutex_unlock(&a->mu);
  return NULL;
}

int alog_start(struct jobq *q, struct alog **out)
{
  *out = NULL;
  struct alog *a = calloc(1, sizeof *a);
  if (!a) return TP_ENOMEM;
  a->q = q;
  if (pthread_mutex_init(&a->mu, NULL) != 0) goto fail_mu;
  if (pthread_cond_init(&a->cv, NULL) != 0) goto fail_cv;
  if (pthread_create(&a->thread, NULL, flusher, a) != 0) goto fail_thread;
  *out = a;
  return 0;
fail_thread:
  pthread_cond_destroy(&a->cv);
fail_cv:
  pthread_mutex_destroy(&a->mu);
fail_mu:
  free(a);
  return TP_EINTERNAL;
}

void alog_add(struct alog *a, const struct jobq_access *row)
{
  if (!a) return;
  pthread_mutex_lock(&a->mu);
  if (a->n >= ALOG_QUEUE_MAX) {
    a->dropped++;
  } else {
    if (a->n == a->cap) {
      size_t cap = a->cap ? a->cap * 2 : 64;
      struct jobq_access *v = realloc(a->pending, cap * sizeof *v);
      if (!v) {
        a->dropped++;
        pthread_mutex_unlock(&a->mu);
        return;
      }
      a->pending = v;
      a->cap = cap;
    }
    a->pending[a->n++] = *row;
    if (a->n == ALOG_BATCH) pthread_cond_signal(&a->cv);
  }
  pthread_mutex_unlock(&a->mu);
}

void alog_stop(struct alog *a)
{
  if (!a) return;
  pthread_mutex_lock(&a->mu);
  a->stop = 1;
  pthread_cond_signal(&a->cv);
  pthread_mutex_unlock(&a->mu);
  pthread_join(a->thread, NULL);
  free(a->pending);
  pthread_cond_destroy(&a->cv);
  pthread_mutex_destroy(&a->mu);
  free(a);
}

void alog_counts(struct alog *a, size_t *written, size_t *dropped)
{
  pthread_mutex_lock(&a->mu);
  *written = a->written;
  *dropped = a->dropped;
  pthread_mutex_unlock(&a->mu);
}
