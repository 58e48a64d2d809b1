/* sched: the one decision of which queued job runs next, under a policy (docs/scheduler.md).
 * Every claim of the worker pool goes through sched_pick with an explicit state: the queue
 * snapshot (the candidates jobq_claim hands over), the slots (total, busy by class), the
 * call-peak forecast (peak.h, as upper calls per 15-minute step from now on), the scheduler's
 * clock and the measured mean service time per profile. The functions are pure: no I/O, no
 * clock, no globals; the server (pool.c, srv.c) and the simulator (tests/tools/server_schedsim.c)
 * fill the same state and call the same code.
 *
 * Policies:
 *   fifo        the oldest job first, whatever its class (the baseline)
 *   priority    on-demand before auto, then the oldest
 *   peak-aware  on-demand first (oldest first: on-demand never waits behind prefetch). Auto jobs
 *               (prefetch) run only within W - r slots, where the reservation r of a 15-minute
 *               step is r = ceil(a + beta * sqrt(a)), a = upper call rate x od_share x mean
 *               service time (the offered on-demand load in slots, od_share the measured share
 *               of calls that found no result), in peak steps, and 0 off-peak (everything runs);
 *               r = 0 while a = 0 (no call has needed a job yet); r is at most W - 1 (W > 1),
 *               and at most W - ceil(p), p the arriving prefetch load in slots (queued auto
 *               work per second over about the last hour): a reservation that starves prefetch
 *               turns it into the very on-demand work it is kept for; the misses raise the
 *               measured od_share, which keeps the reservation full (a loop the simulator
 *               showed: docs/scheduler.md); but never below 1 in a peak step (W > 1): the one
 *               slot that lets an on-demand request start at once. While prefetch is behind
 *               (sched_behind: od_share above 1 - hit_target) a job whose deadline is only the
 *               guess of the next peak (no requested time, neither STAT nor HIGH) ignores r: a
 *               miss raises the queued prefetch job to on-demand, so the misses show that guess
 *               too late, and a slot kept for them is a slot taken from the very jobs they ask
 *               for (a site whose studies carry no urgency or requested time, whose prefetch
 *               the peak outruns: docs/scheduler.md). The reserved slots stay
 *               idle for on-demand work: prefetch starts only if busy prefetch + 1 <= W -
 *               max(r, busy on-demand + 1) (r > 0): a slot running an on-demand job is no slot
 *               for the next request;
 *               and only if the job ends before the reservation grows: r is the maximum over the
 *               steps the job's run covers (preallocation: before a peak, prefetch that would
 *               spill into it is held and its slots stay free for on-demand). Among admissible
 *               prefetch jobs, least slack first: slack = deadline - now - service time, in
 *               whole forecast steps (deadlines are step starts; the seconds between two
 *               profiles' mean run times are noise at that scale), the deadline being the start
 *               of the next predicted peak after the job was queued, or the study's requested
 *               time (jobq_job.wanted_at) when it has one; a STAT study is due when queued
 *               (wanted now) and a HIGH one high_s after, or at the next peak if sooner
 *               (sched_deadline); equal slack (most jobs of a
 *               day share a deadline), the newer first: the requests that come soonest after a
 *               study are for the newest ones (the emergency department's), and a series queued
 *               hours ago and still not asked for is likelier one for the next morning. A STAT
 *               job is ordered first among prefetch but does not take the reserved slots.
 *               Aging: a prefetch job queued for age_s or longer ignores the reservation (still
 *               after on-demand), so no series starves at any load the slots can carry. */
#ifndef SCHED_H
#define SCHED_H

#include <stddef.h>

#include "clock.h"
#include "jobq.h"

enum sched_policy { SCHED_POL_PEAK = 0, SCHED_POL_FIFO = 1, SCHED_POL_PRIORITY = 2 };

#define SCHED_STEPS 192          /* forecast horizon: 48 h of 15-minute steps */
#define SCHED_PROFILES 16        /* profiles with a measured service time */
#define SCHED_AGE_S (12 * 3600.0)  /* default aging limit */
#define SCHED_HIGH_S 3600.0      /* default due time of a HIGH job after it was queued */
#define SCHED_HIT_TARGET 0.95    /* the peak hit rate prefetch aims at (the bar) */

struct sched_prof {
  char name[32];
  double service_s;              /* mean service time, scheduler (virtual) seconds */
  long n;                        /* runs measured */
};

struct sched_state {
  enum sched_policy policy;
  struct clk clk;                /* the scheduler's clock: the caller sets now = clk_now(&clk) */
  double now;                    /* scheduler time (Unix s) of this decision */
  int slots;                     /* W */
  int busy_on_demand, busy_prefetch;  /* running jobs by class */
  double beta;                   /* reserve_beta */
  double od_share;               /* share of calls that need a job (0..1; 1 = every call) */
  double step0, step_s;          /* start of forecast step 0 and the step length (900 s) */
  int nsteps;                    /* steps of the forecast (0: none: no reservation, no peaks) */
  double upper[SCHED_STEPS];     /* predicted upper calls per step */
  unsigned char peak[SCHED_STEPS];  /* the step is a peak bin */
  double age_s;                  /* aging limit (SCHED_AGE_S) */
  double high_s;                 /* a HIGH job is due this long after it was queued (SCHED_HIGH_S) */
  double hit_target;             /* SCHED_HIT_TARGET; 0: prefetch is never taken to be behind */
  double default_service_s;      /* for a profile not measured yet */
  double pf_sum, pf_at;          /* arriving prefetch work: decayed sum of service seconds, its time */
  int nprof;
  struct sched_prof prof[SCHED_PROFILES];
};

/* A state with no forecast, policy peak-aware, beta 1.5, od_share SCHED_OD_START, step 900 s, age SCHED_AGE_S,
 * hit target SCHED_HIT_TARGET, default service 120 s, the identity clock (real time). */
void sched_state_init(struct sched_state *s, int slots);
/* "peak-aware" | "fifo" | "priority" -> *out; 0 or TP_EINVAL. */
int sched_policy_parse(const char *name, enum sched_policy *out);
const char *sched_policy_name(enum sched_policy p);
#define SCHED_OD_WINDOW 50.0     /* first requests the measured od_share averages over */
#define SCHED_OD_START 0.0       /* od_share before any request: no evidence that calls need jobs */

/* Adds one result request to the measured od_share: miss = it found no result (202). An
 * exponential mean over about SCHED_OD_WINDOW requests. */
void sched_observe_call(struct sched_state *s, int miss);
#define SCHED_PF_TAU_S 3600.0    /* the arriving prefetch load is averaged over about an hour */

/* Adds one prefetch job queued at t (scheduler time) with the given expected service seconds
 * to the measured arriving prefetch load. */
void sched_observe_prefetch(struct sched_state *s, double t, double service_s);
/* The arriving prefetch load at t, in slots: queued prefetch service seconds per second over
 * about the last SCHED_PF_TAU_S. */
double sched_prefetch_load(const struct sched_state *s, double t);
/* Adds one measured run (scheduler seconds) of profile to its mean (a running mean over the
 * first 20 runs, then an exponential one with weight 1/20). */
void sched_observe_service(struct sched_state *s, const char *profile, double seconds);
/* The mean service time of profile (default_service_s if not measured); profile NULL: the mean
 * over the measured profiles weighted by their runs (what an on-demand job is expected to take). */
double sched_service(const struct sched_state *s, const char *profile);
/* Prefetch is behind: the measured od_share (the share of recent requests that missed) is above
 * 1 - hit_target. Then the requests that miss are for the queued prefetch jobs themselves, and a
 * prefetch job whose deadline is only the guess of the next peak (no requested time, neither STAT
 * nor HIGH) ignores the reservation (sched_pick). */
int sched_behind(const struct sched_state *s);
/* The reservation r (slots kept for on-demand work) in the step containing t (0 off-peak,
 * outside the forecast, or without one). */
int sched_reserve(const struct sched_state *s, double t);
/* The largest reservation over [t0, t1). */
int sched_reserve_max(const struct sched_state *s, double t0, double t1);
/* The start of the next predicted peak after t: the first peak step after t that follows at
 * least SCHED_PEAK_GAP_S of off-peak steps (or only off-peak steps back to the forecast's start);
 * t inside a peak: the next peak after this one; 0 if none in the forecast. A shorter dip (the
 * noon dip of the call-peak curve, or a bin the learned counts left just under the threshold) is
 * inside the day's peak, not the start of a new one: the night separates two peaks. */
#define SCHED_PEAK_GAP_S (4 * 3600.0)
double sched_next_peak(const struct sched_state *s, double t);
/* The deadline of a job for least-slack ordering: its requested time (wanted_at, already on the
 * scheduler's clock) if it has one, else the next peak after it was queued (its creation plus a
 * day if the forecast has none); STAT: its creation (wanted now); HIGH: at most high_s after its
 * creation. A job's created_at is real Unix time (the queue's): it is mapped to the scheduler's
 * clock with clk_map(&s->clk, ...). */
double sched_deadline(const struct sched_state *s, const struct jobq_job *j);
/* A study's requested time from its DICOM: da a DA (YYYYMMDD), tm a TM (HH[MM[SS[.F]]], or the
 * older HH:MM:SS; "" = the day's start), offset the dataset's Timezone Offset From UTC (0008,0201)
 * (+HHMM/-HHMM; "" = the wall clock of tz: an IANA zone, "" or NULL the process's TZ, see
 * peak_local_time). Padding spaces are ignored. 0 and *out (Unix s); TP_ENOENT if da and tm are
 * both empty (no requested time); TP_EINVAL if either cannot be read as written, or names a time
 * that does not exist (the caller ignores it: an unreadable time is never trusted). */
int sched_dicom_time(const char *da, const char *tm, const char *offset, const char *tz, double *out);
/* The index in v[0..n) of the job to start now in one free slot, or -1 to start none. state is
 * a struct sched_state (borrowed, read only), or NULL for the priority order. Pure. */
int sched_pick(void *state, const struct jobq_job *v, size_t n);

#endif
