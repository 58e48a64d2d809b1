/* tpool: fork-join threads and the thread counts (see tpool.h). */
#include "tpool.h"

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#include "tp_err.h"

static int env_threads(const char *name)
{
  const char *e = getenv(name);
  return e && *e && atoi(e) > 0 ? atoi(e) : 0;
}

int tpool_default_threads(void)
{
  static int cached;
  if (cached) return cached;
  int n = env_threads("TP_WORKER_THREADS"); /* a cap for offline commands (jobs carry a count) */
  if (n <= 0) n = env_threads("TP_THREADS");
  if (n <= 0) {
    long c = sysconf(_SC_NPROCESSORS_ONLN);
    n = c > 0 ? (int)c : 1;
  }
  if (n > TPOOL_DEFAULT_MAX) n = TPOOL_DEFAULT_MAX;
  cached = n;
  return n;
}

int tpool_idle_threads(void)
{
  int env = env_threads("TP_WORKER_THREADS");
  if (env > 0) return env > TPOOL_DEFAULT_MAX ? TPOOL_DEFAULT_MAX : env;
  long n = sysconf(_SC_NPROCESSORS_ONLN);
  /* no cap given: the CPUs left idle (at least one). On a busy machine more threads than idle
   * CPUs only wait for each other (measured: slower than one thread). Idle by the 1-minute load
   * average, or by the tasks runnable right now (/proc/loadavg's 4th field, this one excluded),
   * whichever sees more: the average lags a minute behind a burst that has ended (a build just
   * finished), the instantaneous count alone would follow every short-lived process. */
  double la;
  long running = 0, total = 0;
  FILE *lf = fopen("/proc/loadavg", "r");
  int got = lf ? fscanf(lf, "%lf %*f %*f %ld/%ld", &la, &running, &total) : 0;
  if (lf) fclose(lf);
  if (n > 1 && got == 3 && la >= 0 && running >= 1) {
    long idle_avg = n - (long)(la + 0.5), idle_now = n - (running - 1);
    long idle = idle_avg > idle_now ? idle_avg : idle_now;
    n = idle < 1 ? 1 : idle;
  } else if (n > 1 && getloadavg(&la, 1) == 1 && la >= 0) {
    long idle = n - (long)(la + 0.5);
    n = idle < 1 ? 1 : idle;
  }
  return n < 1 ? 1 : n > TPOOL_DEFAULT_MAX ? TPOOL_DEFAULT_MAX : (int)n;
}

/* ---- fork-join ---- */

struct job {
  void (*fn)(void *, int, int);
  void *arg;
  int t, nt;
};

static void *job_main(void *p)
{
  struct job *j = p;
  j->fn(j->arg, j->t, j->nt);
  return NULL;
}

int tpool_run(int nthreads, void (*fn)(void *arg, int t, int nt), void *arg)
{
  if (nthreads <= 0) nthreads = tpool_default_threads();
  if (nthreads > TPOOL_MAX) nthreads = TPOOL_MAX;
  pthread_t th[TPOOL_MAX];
  struct job jobs[TPOOL_MAX];
  int started = 0;
  for (int t = 1; t < nthreads; t++) {
    jobs[t] = (struct job){fn, arg, t, nthreads};
    if (pthread_create(&th[t], NULL, job_main, &jobs[t])) break;
    started = t;
  }
  /* slice 0 here, and the slices whose thread could not be started (threads 1..started run the
   * others): every slice runs exactly once, whatever fn accumulates */
  fn(arg, 0, nthreads);
  for (int t = started + 1; t < nthreads; t++) fn(arg, t, nthreads);
  for (int t = 1; t <= started; t++) pthread_join(th[t], NULL);
  return 0;
}

/* ---- a loop over independent items: each thread takes the next index ---- */

struct loop {
  int n, next;
  pthread_mutex_t mu;
  int (*fn)(void *ctx, int i, char *why, size_t whylen); /* 0 or a TP_E* code */
  void *ctx;
  int rc, rc_index; /* the error of the lowest index, for a deterministic message */
  char why[600];
};

static void loop_thread(void *arg, int t, int nt)
{
  struct loop *p = arg;
  char why[600];
  (void)t;
  (void)nt;
  for (;;) {
    pthread_mutex_lock(&p->mu);
    int i = p->next++;
    int stop = i >= p->n || (p->rc && p->rc_index < i);
    pthread_mutex_unlock(&p->mu);
    if (stop) break;
    why[0] = 0;
    int r = p->fn(p->ctx, i, why, sizeof why);
    if (r) {
      pthread_mutex_lock(&p->mu);
      if (!p->rc || i < p->rc_index) {
        p->rc = r;
        p->rc_index = i;
        snprintf(p->why, sizeof p->why, "%s", why);
      }
      pthread_mutex_unlock(&p->mu);
    }
  }
}

int tpool_for(int n, int nthreads, int (*fn)(void *ctx, int i, char *why, size_t whylen),
              void *ctx, char *err, size_t errlen)
{
  struct loop p = {.n = n, .fn = fn, .ctx = ctx};
  if (nthreads > n) nthreads = n;
  if (nthreads < 1) nthreads = 1;
  pthread_mutex_init(&p.mu, NULL);
  tpool_run(nthreads, loop_thread, &p);
  pthread_mutex_destroy(&p.mu);
  if (p.rc) tp_fail(err, errlen, p.rc, "%s", p.why);
  return p.rc;
}
