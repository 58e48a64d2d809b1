/* pool: the worker pool. A fixed number of slots (cfg workers); each runs one job as its own
 * process, `tetrapacs-worker run DATA/tmp/job-<id>.json`, started with uv_spawn on the server's
 * libuv loop, so that a crashing, hanging or runaway job never touches the listener, the index
 * or the API. The pool claims jobs from the queue (jobq_claim with sched_pick: the one
 * scheduling decision), writes each job's spec, parses the worker's event lines (proto/wevent.h)
 * into the job's progress, enforces the time limit (the worker applies its own address-space
 * limit, niceness and thread count from the spec), and ends the job: done with its result
 * (sizes and hashes checked against the files), failed with the reason (input errors at once;
 * crashes, signals, time-outs, out of memory and I/O errors after job_max_attempts runs with
 * exponential back-off), or cancelled. Loop thread only, except pool_kick. */
#ifndef POOL_H
#define POOL_H

#include <uv.h>

#include "cfg.h"
#include "idx.h"
#include "jobq.h"
#include "store.h"

struct pool;
struct sched_state;

/* Borrowed; all outlive the pool. */
struct pool_env {
  const struct cfg *cfg;
  struct jobq *jobq;
  struct idx *idx;
  struct store *store;
  struct sched_state *sched;   /* the scheduler's state (srv.c refreshes its forecast; the pool fills
                                  now, the busy slots and the measured service times); loop thread
                                  only; NULL: the priority order */
};

/* Creates the pool on loop and starts taking jobs. Before that, the jobs the last run left
 * running (the server died) go back to the queue with their attempt counted, a leftover worker
 * of theirs is killed and their half-written outputs removed. *out is stopped with pool_stop and
 * freed with pool_free. */
int pool_start(uv_loop_t *loop, const struct pool_env *env, struct pool **out, char *err, size_t errlen);
/* Wakes the pool to claim at once (a job was queued). Any thread. */
void pool_kick(struct pool *p);
/* Stops taking jobs; running ones may finish within grace_s, then they are killed and queued
 * again (the attempt not counted). done(arg) is called on the loop when no job runs and every
 * handle of the pool is closed. */
void pool_stop(struct pool *p, int grace_s, void (*done)(void *arg), void *arg);
/* After done was called (or if pool_start failed: NULL is a no-op). */
void pool_free(struct pool *p);
/* Jobs running now (loop thread). */
int pool_busy(const struct pool *p);

/* The path of tetrapacs-worker: cfg worker_path, else beside the running tetrapacsd. */
int pool_worker_path(const struct cfg *cfg, char *buf, size_t n);

#endif
