/* api_schedule: GET /api/v1/schedule, the prefetch scheduler's view (docs/scheduler.md): the
 * policy, the clock, the 96 bins of today's day type (the model's mean and upper calls per
 * 15 minutes, and which are peak bins), the calls counted today so far, the current reservation,
 * the reservation planned for each remaining bin of today, od_share, the measured service times, and the queue by class
 * with its jobs (their urgency, requested time and deadline).
 *
 * srv.c publishes a snapshot after each model update (api_schedule_publish, copied under a mutex
 * of this module); the handler serves the latest one and counts the queue itself. Before the
 * first update the handler answers 503. */
#ifndef API_SCHEDULE_H
#define API_SCHEDULE_H

#include "http.h"
#include "peak.h"
#include "sched.h"

struct api_schedule_view {
  char policy[16];
  char timezone[64];             /* "" = the system's */
  double clock_now;              /* the scheduler's time at publication (Unix s) */
  double clock_speed;
  int virtual_clock;             /* clock_start was set */
  int ymd, day_type;             /* today (local) and its day type (enum peak_daytype) */
  double mean[PEAK_BINS], upper[PEAK_BINS], today[PEAK_BINS];
  unsigned char peak[PEAK_BINS];
  int bin_now;                   /* the wall-clock bin of clock_now */
  int slots, reserve;            /* W and the reservation r now */
  int reserve_bin[PEAK_BINS];    /* r over the rest of today per bin, from the forecast (-1: past) */
  double od_share;
  double next_peak;              /* start of the next predicted peak (0: none in the forecast) */
  long calls_seen, calls_counted;  /* rows read from the access log, calls after the dedupe */
  int nprof;
  struct sched_prof prof[SCHED_PROFILES];
  struct sched_state sched;      /* the pool's state at publication: its policy, clock and forecast
                                  * give each job's deadline as the next claim computes it */
};

#define API_SCHEDULE_JOBS 100    /* queued and running jobs listed in the view's queue */

/* Copies v as the view to serve (any thread). */
void api_schedule_publish(const struct api_schedule_view *v);
/* The deadline by which the scheduler orders job j (sched_deadline over the last published
 * state), Unix s on the scheduler's clock: 0 and *out; TP_ENOENT when it orders j by none: the
 * policy is not peak-aware, j is on-demand (served first, the oldest first) or neither queued nor
 * running, or no view is published yet. Any thread. */
int api_schedule_deadline(const struct jobq_job *j, double *out);
int api_schedule_get(const struct http_req *req, struct http_resp *resp);

#endif
