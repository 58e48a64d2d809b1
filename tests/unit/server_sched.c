/* Unit tests for server/sched.c and the clock it reads (server/clock.c): the reservation and its
 * formula and caps, prefetch only within W - r and only if it ends before the reservation grows,
 * the reservation ignored by jobs due at the next peak's guess while prefetch is behind its
 * target (the misses are its own queued jobs),
 * least slack first (in whole steps: two profiles' few seconds apart do not order the jobs), the
 * next peak after at least SCHED_PEAK_GAP_S off-peak (a dip inside the peak starts none),
 * on-demand never behind prefetch (checked over many random states), aging
 * (no starvation), fifo and priority orders; the clock's mapping and --clock-start. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <cmocka.h>

#include "sched.h"
#include "tp_err.h"

#define T0 1767225600.0   /* a step boundary */

/* A forecast of 192 steps from T0: off-peak for steps [0, 4), peak [4, 40) with u calls per
 * step needing a job (upper calls u / OD per step, od_share OD: prefetch on target, not behind),
 * off-peak after. */
#define OD 0.01
static void forecast(struct sched_state *s, double u)
{
  s->od_share = OD;
  s->step0 = T0;
  s->step_s = 900;
  s->nsteps = SCHED_STEPS;
  for (int i = 0; i < SCHED_STEPS; i++) {
    s->peak[i] = i >= 4 && i < 40;
    s->upper[i] = (s->peak[i] ? u : u / 10) / OD;
  }
}

static struct jobq_job job(int64_t id, enum jobq_class cls, double created, const char *profile)
{
  struct jobq_job j;
  memset(&j, 0, sizeof j);
  j.id = id;
  j.cls = cls;
  j.created_at = created;
  snprintf(j.series_uid, sizeof j.series_uid, "1.2.%lld", (long long)id);
  snprintf(j.profile, sizeof j.profile, "%s", profile);
  j.state = JOBQ_QUEUED;
  return j;
}

static void reservation_formula(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  forecast(&s, 15);
  sched_observe_service(&s, "ct-bone", 60);
  /* a = 1500 / 900 * 0.01 * 60 = 1; r = ceil(1 + 1.5 * 1) = 3 */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 3);
  assert_int_equal(sched_reserve(&s, T0), 0);               /* off-peak: everything runs */
  assert_int_equal(sched_reserve(&s, T0 + 50 * 900), 0);
  assert_int_equal(sched_reserve(&s, T0 - 10), 0);          /* outside the forecast */
  s.od_share = 0.25 * OD;                                     /* a = 0.25: ceil(0.25 + 0.75) = 1 */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 1);
  s.od_share = 0.04 * OD;                                     /* a = 0.04: still the one slot */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 1);
  s.od_share = 0;                                             /* no call has needed a job: none */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 0);
  s.od_share = 0.06 * OD;                                     /* a = 0.06: ceil(0.06 + 0.37) = 1 */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 1);
  s.od_share = OD;
  s.beta = 0;                                                 /* a = 1 exactly: r = 1 */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 1);
  s.beta = 1.5;
  forecast(&s, 1000);                                         /* a huge peak: r capped at W - 1 */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 3);
  s.slots = 1;                                                /* one slot: r may take it */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 1);
  s.slots = 4;
  s.nsteps = 0;                                               /* no forecast: no reservation */
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 0);
  /* the reservation over a run: the largest of the steps it covers */
  forecast(&s, 15);
  assert_int_equal(sched_reserve_max(&s, T0, T0 + 3 * 900), 0);
  assert_int_equal(sched_reserve_max(&s, T0 + 3 * 900 + 800, T0 + 3 * 900 + 850), 0);
  assert_int_equal(sched_reserve_max(&s, T0 + 3 * 900 + 800, T0 + 4 * 900 + 1), 3);
  assert_true(sched_next_peak(&s, T0) == T0 + 4 * 900);
  assert_true(sched_next_peak(&s, T0 + 10 * 900) == 0);      /* inside the only peak: none after */
  for (int i = 100; i < 136; i++) s.peak[i] = 1;              /* a second peak */
  assert_true(sched_next_peak(&s, T0 + 10 * 900) == T0 + 100 * 900);
  /* a dip shorter than SCHED_PEAK_GAP_S inside a peak (the noon dip) starts no new one; a gap of
   * SCHED_PEAK_GAP_S does */
  for (int i = 20; i < 24; i++) s.peak[i] = 0;
  assert_true(sched_next_peak(&s, T0 + 10 * 900) == T0 + 100 * 900);
  for (int i = 52; i < 52 + (int)(SCHED_PEAK_GAP_S / 900); i++) s.peak[i] = 0;   /* peak [4, 52) then the gap */
  for (int i = 52 + (int)(SCHED_PEAK_GAP_S / 900); i < 80; i++) s.peak[i] = 1;
  for (int i = 40; i < 52; i++) s.peak[i] = 1;
  assert_true(sched_next_peak(&s, T0 + 10 * 900) == T0 + (52 + SCHED_PEAK_GAP_S / 900) * 900);
  assert_true(sched_next_peak(&s, T0) == T0 + 4 * 900);
}

/* The reservation leaves prefetch the slots its arriving work needs. */
static void prefetch_load_caps_reservation(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  forecast(&s, 15);                     /* r = 3 in the peak (reservation_formula) */
  sched_observe_service(&s, "ct-bone", 60);
  s.now = T0 + 5 * 900;
  assert_true(sched_prefetch_load(&s, s.now) == 0);
  assert_int_equal(sched_reserve(&s, s.now), 3);
  /* 150 jobs of 60 s queued over the last hour: 1.58 slots (the decayed mean) -> 2 kept */
  for (int i = 0; i < 150; i++) sched_observe_prefetch(&s, s.now - 3600 + i * 24, 60);
  double p = sched_prefetch_load(&s, s.now);
  assert_true(p > 1.2 && p < 2.0);
  assert_int_equal(sched_reserve(&s, s.now), 2);
  struct jobq_job v[1] = {job(1, JOBQ_AUTO, T0, "ct-bone")};
  s.busy_prefetch = 1;                  /* the second prefetch slot is free */
  assert_int_equal(sched_pick(&s, v, 1), 0);
  /* an overload of arriving work: the reservation down to the one slot, never to none */
  for (int i = 0; i < 400; i++) sched_observe_prefetch(&s, s.now - 600 + i, 60);
  assert_int_equal(sched_reserve(&s, s.now), 1);
  s.busy_prefetch = 3;                  /* the three unreserved slots busy: the fourth is kept */
  assert_int_equal(sched_pick(&s, v, 1), -1);
  s.busy_prefetch = 2;
  s.busy_on_demand = 1;                 /* an on-demand job in the reserved slot: one more stays idle */
  assert_int_equal(sched_pick(&s, v, 1), -1);
  s.busy_prefetch = 1;
  assert_int_equal(sched_pick(&s, v, 1), 0);
  s.busy_on_demand = 0;
  /* the load decays: two hours later with nothing queued it is small again */
  assert_true(sched_prefetch_load(&s, s.now + 4 * 3600) < 0.6);
  assert_true(fabs(sched_service(&s, NULL) - 60) < 1e-9);
}

/* Prefetch behind its target (od_share above 1 - hit_target): the requests that miss are for the
 * queued prefetch jobs, so a job whose deadline is only the next peak's guess takes the slot kept
 * idle for them; a job with a requested time or STAT/HIGH keeps to the reservation; on target the
 * one reserved slot stays idle as before. */
static void behind_releases_reservation(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  assert_true(s.hit_target == SCHED_HIT_TARGET);
  forecast(&s, 15);
  sched_observe_service(&s, "ct-bone", 60);
  s.now = T0 + 5 * 900;
  for (int i = 0; i < 400; i++) sched_observe_prefetch(&s, s.now - 600 + i, 60);   /* the peak outruns the slots */
  struct jobq_job v[2] = {job(1, JOBQ_AUTO, T0 + 4 * 900, "ct-bone"), job(2, JOBQ_ON_DEMAND, T0 + 4 * 900 + 60, "ct-bone")};
  struct jobq_job tagged[3] = {job(3, JOBQ_AUTO, T0 + 4 * 900, "ct-bone"), job(4, JOBQ_AUTO, T0 + 4 * 900, "ct-bone"),
                               job(5, JOBQ_AUTO, T0 + 4 * 900, "ct-bone")};
  tagged[0].urgency = JOBQ_URG_ROUTINE;
  tagged[0].wanted_at = T0 + 100 * 900;                 /* tomorrow's rounds */
  tagged[1].urgency = JOBQ_URG_HIGH;
  tagged[2].urgency = JOBQ_URG_STAT;
  struct jobq_job routine = job(6, JOBQ_AUTO, T0 + 4 * 900, "ct-bone");
  routine.urgency = JOBQ_URG_ROUTINE;                   /* a priority alone: the next peak's guess */
  s.busy_prefetch = 3;
  /* on target (1 % of the calls miss): the floor of one slot, kept idle */
  assert_false(sched_behind(&s));
  assert_int_equal(sched_reserve(&s, s.now), 1);
  assert_int_equal(sched_pick(&s, v, 1), -1);
  /* a third of the calls miss (an untagged site's peak): behind; the reservation is still 1, but a
   * job due only at the next peak's guess takes the idle slot */
  s.od_share = 0.33;
  assert_true(sched_behind(&s));
  assert_int_equal(sched_reserve(&s, s.now), 1);
  assert_int_equal(sched_pick(&s, v, 1), 0);
  assert_int_equal(sched_pick(&s, &routine, 1), 0);
  assert_int_equal(sched_pick(&s, v, 2), 1);           /* on-demand still before prefetch */
  for (int i = 0; i < 3; i++) assert_int_equal(sched_pick(&s, &tagged[i], 1), -1);   /* real deadlines: kept out */
  s.busy_prefetch = 2;
  s.busy_on_demand = 1;                                 /* no idle slot beside a running on-demand job */
  assert_int_equal(sched_pick(&s, v, 1), 0);
  assert_int_equal(sched_pick(&s, &tagged[0], 1), -1);
  s.busy_on_demand = 0;
  s.busy_prefetch = 3;
  /* the bound: 1 - 0.95 = 0.05 of the calls missing */
  s.od_share = 0.045;                                   /* on target: the slot kept */
  assert_false(sched_behind(&s));
  assert_int_equal(sched_pick(&s, v, 1), -1);
  s.od_share = 0.055;                                   /* behind */
  assert_true(sched_behind(&s));
  assert_int_equal(sched_pick(&s, v, 1), 0);
  s.hit_target = 0;                                     /* no target: never behind, the slot kept */
  assert_false(sched_behind(&s));
  assert_int_equal(sched_pick(&s, v, 1), -1);
  s.hit_target = SCHED_HIT_TARGET;
  s.od_share = 0;                                       /* no miss seen: not behind (and r = 0: a = 0) */
  assert_false(sched_behind(&s));
}

static void service_means(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 2);
  assert_true(sched_service(&s, "ct-bone") == 120);
  sched_observe_service(&s, "ct-bone", 50);
  sched_observe_service(&s, "ct-bone", 70);
  assert_true(fabs(sched_service(&s, "ct-bone") - 60) < 1e-9);
  sched_observe_service(&s, "ct-bone", -1);                   /* not a run time: ignored */
  assert_true(fabs(sched_service(&s, "ct-bone") - 60) < 1e-9);
  enum sched_policy p;
  assert_int_equal(sched_policy_parse("fifo", &p), 0);
  assert_int_equal(p, SCHED_POL_FIFO);
  assert_int_equal(sched_policy_parse("peak-aware", &p), 0);
  assert_int_equal(p, SCHED_POL_PEAK);
  assert_int_equal(sched_policy_parse("lifo", &p), TP_EINVAL);
  assert_string_equal(sched_policy_name(SCHED_POL_PRIORITY), "priority");
  /* od_share: an exponential mean of the misses, from SCHED_OD_START */
  assert_true(s.od_share == SCHED_OD_START);
  for (int i = 0; i < 500; i++) sched_observe_call(&s, 1);
  assert_true(s.od_share > 0.99);
  for (int i = 0; i < 500; i++) sched_observe_call(&s, i % 4 == 0);
  assert_true(fabs(s.od_share - 0.25) < 0.05);
}

static void prefetch_within_w_minus_r(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  forecast(&s, 15);                     /* r = 3 in the peak */
  sched_observe_service(&s, "ct-bone", 60);
  struct jobq_job v[1] = {job(1, JOBQ_AUTO, T0 - 100, "ct-bone")};
  s.now = T0 + 5 * 900;                 /* in the peak: W - r = 1 prefetch slot */
  s.busy_prefetch = 0;
  assert_int_equal(sched_pick(&s, v, 1), 0);
  s.busy_prefetch = 1;
  assert_int_equal(sched_pick(&s, v, 1), -1);
  s.busy_prefetch = 0;
  s.busy_on_demand = 2;                 /* on-demand work inside its reservation: prefetch still gets 1 */
  assert_int_equal(sched_pick(&s, v, 1), 0);
  s.busy_on_demand = 3;                 /* all three reserved slots run on-demand work: the last slot
                                         * stays idle for the next request */
  assert_int_equal(sched_pick(&s, v, 1), -1);
  /* off-peak everything runs */
  s.now = T0 + 100;
  s.busy_on_demand = 0;
  s.busy_prefetch = 3;
  assert_int_equal(sched_pick(&s, v, 1), 0);
  /* preallocation: 600 s before the peak, a 60 s job fits before the reservation grows, a 1800 s
   * one would run into it: with 2 prefetch jobs running it is held, its slot kept */
  struct jobq_job w[2] = {job(2, JOBQ_AUTO, T0 - 100, "ct-bone"), job(3, JOBQ_AUTO, T0 - 200, "mr-brain")};
  s.default_service_s = 1800;           /* mr-brain, not measured; on-demand work is ct-bone's 60 s */
  s.now = T0 + 4 * 900 - 600;
  s.busy_prefetch = 2;
  assert_int_equal(sched_pick(&s, w, 2), 0);          /* ct-bone: ends before the peak */
  assert_int_equal(sched_pick(&s, w + 1, 1), -1);     /* mr-brain: would spill into it */
  s.busy_prefetch = 0;
  assert_int_equal(sched_pick(&s, w + 1, 1), 0);      /* within W - r = 1 even in the peak */
}

static void least_slack_first(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  forecast(&s, 2);                      /* a = 2 / 900 * 630 = 1.4: r = 3 */
  sched_observe_service(&s, "ct-bone", 60);
  sched_observe_service(&s, "mr-brain", 1200);
  assert_int_equal(sched_reserve(&s, T0 + 5 * 900), 3);
  s.now = T0 + 100;
  /* the same deadline (the peak at step 4): the longer job has less slack (2300 s against
   * 3440 s: steps 2 and 3) */
  struct jobq_job v[3] = {job(1, JOBQ_AUTO, T0, "ct-bone"), job(2, JOBQ_AUTO, T0 + 10, "mr-brain"),
                          job(3, JOBQ_AUTO, T0 + 20, "ct-bone")};
  assert_int_equal(sched_pick(&s, v, 3), 1);
  /* equal slack (same deadline and profile): the newer first, whatever the order handed over */
  struct jobq_job e[3] = {job(12, JOBQ_AUTO, T0 + 10, "ct-bone"), job(11, JOBQ_AUTO, T0 + 30, "ct-bone"),
                          job(13, JOBQ_AUTO, T0 + 20, "ct-bone")};
  assert_int_equal(sched_pick(&s, e, 3), 1);
  /* slacks within one step are equal: a profile a few seconds longer does not put all its jobs
   * before the shorter one's; the newer goes first */
  struct sched_state t;
  sched_state_init(&t, 4);
  forecast(&t, 2);
  sched_observe_service(&t, "ct-bone", 63);
  sched_observe_service(&t, "mr-brain", 70);
  t.now = T0 + 100;
  struct jobq_job m[2] = {job(21, JOBQ_AUTO, T0 + 10, "mr-brain"), job(22, JOBQ_AUTO, T0 + 20, "ct-bone")};
  assert_int_equal(sched_pick(&t, m, 2), 1);
  /* a job queued during the peak has the next peak (tomorrow's) as deadline: the pre-peak
   * backlog comes first although it is younger in id order */
  for (int i = 100; i < 136; i++) s.peak[i] = 1;
  s.now = T0 + 20 * 900;
  struct jobq_job w[2] = {job(5, JOBQ_AUTO, T0 + 10 * 900, "mr-brain"), job(6, JOBQ_AUTO, T0 + 50, "ct-bone")};
  assert_int_equal(sched_pick(&s, w, 2), 1);
  assert_true(sched_deadline(&s, &w[0]) == T0 + 100 * 900);
  assert_true(sched_deadline(&s, &w[1]) == T0 + 4 * 900);
}

/* The study's urgency and requested time (jobq_job.urgency, wanted_at): the deadline and so the
 * order of least slack. */
static void urgency_and_requested_time(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 4);
  forecast(&s, 2);                      /* the peak at step 8; a second one at step 100 */
  for (int i = 4; i < 8; i++) s.peak[i] = 0;
  for (int i = 100; i < 136; i++) s.peak[i] = 1;
  sched_observe_service(&s, "ct-bone", 60);
  s.now = T0 + 100;
  struct jobq_job plain = job(1, JOBQ_AUTO, T0, "ct-bone"), stat = job(2, JOBQ_AUTO, T0 + 50, "ct-bone");
  struct jobq_job high = job(3, JOBQ_AUTO, T0 + 60, "ct-bone"), want = job(4, JOBQ_AUTO, T0 + 70, "ct-bone");
  stat.urgency = JOBQ_URG_STAT;
  high.urgency = JOBQ_URG_HIGH;
  want.urgency = JOBQ_URG_ROUTINE;
  want.wanted_at = T0 + 110 * 900;      /* the next morning, after tomorrow's peak start */
  assert_true(sched_deadline(&s, &plain) == T0 + 8 * 900);     /* none: the next peak, as before */
  assert_true(sched_deadline(&s, &stat) == T0 + 50);            /* STAT: wanted now */
  assert_true(sched_deadline(&s, &high) == T0 + 60 + SCHED_HIGH_S);   /* HIGH: an hour, before the peak */
  assert_true(sched_deadline(&s, &want) == T0 + 110 * 900);    /* a requested time wins over the peak */
  struct jobq_job late_high = job(5, JOBQ_AUTO, T0 + 7 * 900 + 600, "ct-bone");
  late_high.urgency = JOBQ_URG_HIGH;   /* queued 5 minutes before the peak: due at its start */
  assert_true(sched_deadline(&s, &late_high) == T0 + 8 * 900);
  struct jobq_job soon = want;
  soon.wanted_at = T0 + 1200;           /* a requested time before the peak */
  assert_true(sched_deadline(&s, &soon) == T0 + 1200);
  /* least slack: STAT, then the HIGH one, then the night's plain job, then the requested time */
  struct jobq_job v[4] = {plain, want, high, stat};
  assert_int_equal(sched_pick(&s, v, 4), 3);
  assert_int_equal(sched_pick(&s, v, 3), 2);
  assert_int_equal(sched_pick(&s, v, 2), 0);
  /* the requested time is on the scheduler's clock as the DICOM wrote it: a virtual clock maps
   * the queue time, not the requested time */
  struct sched_state t = s;
  clk_init(&t.clk, 1000, T0, 60);
  struct jobq_job w = job(6, JOBQ_AUTO, 1000, "ct-bone");
  w.wanted_at = T0 + 7200;
  assert_true(sched_deadline(&t, &w) == T0 + 7200);
  w.urgency = JOBQ_URG_STAT;
  assert_true(sched_deadline(&t, &w) == T0);                   /* queued at real 1000 = virtual T0 */
  /* a STAT job does not take the reserved slots (it is ordered first, not admitted first) */
  forecast(&s, 15);                     /* r = 3 in the peak */
  s.now = T0 + 5 * 900;
  s.busy_prefetch = 1;
  assert_int_equal(sched_pick(&s, &stat, 1), -1);
  /* a priority as DICOM writes it: the defined terms, any case, padded; anything else none */
  assert_int_equal(jobq_urgency_parse("STAT"), JOBQ_URG_STAT);
  assert_int_equal(jobq_urgency_parse("high "), JOBQ_URG_HIGH);
  assert_int_equal(jobq_urgency_parse(" ROUTINE"), JOBQ_URG_ROUTINE);
  assert_int_equal(jobq_urgency_parse("MEDIUM"), JOBQ_URG_MEDIUM);
  assert_int_equal(jobq_urgency_parse("LOW"), JOBQ_URG_LOW);
  assert_int_equal(jobq_urgency_parse("URGENT"), JOBQ_URG_NONE);
  assert_int_equal(jobq_urgency_parse("STATX"), JOBQ_URG_NONE);
  assert_int_equal(jobq_urgency_parse(""), JOBQ_URG_NONE);
  assert_int_equal(jobq_urgency_parse(NULL), JOBQ_URG_NONE);
  assert_string_equal(jobq_urgency_name(JOBQ_URG_STAT), "STAT");
  assert_string_equal(jobq_urgency_name(JOBQ_URG_NONE), "");
}

/* A requested time read from the DICOM: DA and TM as written (the zone's wall clock, or the
 * dataset's offset from UTC), and every form that must be refused rather than trusted. */
static void dicom_requested_time(void **state)
{
  (void)state;
  const char *tz = "Europe/Berlin";
  double t = -1;
  assert_int_equal(sched_dicom_time("20261209", "073000", "", tz, &t), 0);
  assert_true(t == 1796797800);                                     /* 06:30Z: CET, +1 h */
  assert_int_equal(sched_dicom_time("20261209 ", "073015.123456", NULL, tz, &t), 0);
  assert_true(t == 1796797815);
  assert_int_equal(sched_dicom_time("20261209", "07:30:15", "", tz, &t), 0);   /* the older form */
  assert_true(t == 1796797815);
  assert_int_equal(sched_dicom_time("20261209", "0730", "", tz, &t), 0);
  assert_true(t == 1796797800);
  assert_int_equal(sched_dicom_time("20261209", "07", "", tz, &t), 0);
  assert_true(t == 1796797800 - 1800);
  assert_int_equal(sched_dicom_time("20261209", "", "", tz, &t), 0);          /* a day: its start */
  assert_true(t == 1796770800);
  assert_int_equal(sched_dicom_time("20261209", "073000", "-0500", tz, &t), 0);   /* the dataset's zone */
  assert_true(t == 1796819400);
  assert_int_equal(sched_dicom_time("20261025", "023000", "", tz, &t), 0);   /* repeated hour: first pass */
  assert_true(t == 1792888200);
  assert_int_equal(sched_dicom_time("", "", "", tz, &t), TP_ENOENT);          /* none given */
  assert_int_equal(sched_dicom_time(NULL, NULL, NULL, tz, &t), TP_ENOENT);
  const char *bad[][3] = {
    {"", "073000", ""},          /* a time without a day */
    {"2026129", "073000", ""},  {"2026-12-09", "073000", ""}, {"20261309", "073000", ""},
    {"20260230", "073000", ""},  /* 30 February */
    {"20261209", "2430", ""},   {"20261209", "0760", ""},     {"20261209", "073", ""},
    {"20261209", "07300", ""},  {"20261209", "073000.", ""},  {"20261209", "0730.5", ""},
    {"20261209", "7:30", ""},   {"20261209", "ab3000", ""},
    {"20260329", "023000", ""},  /* the hour daylight saving skips in Berlin */
    {"20261209", "073000", "0100"}, {"20261209", "073000", "+1500"}, {"20261209", "073000", "+01:00"},
  };
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
    t = -1;
    assert_int_equal(sched_dicom_time(bad[i][0], bad[i][1], bad[i][2], tz, &t), TP_EINVAL);
    assert_true(t == -1);                                          /* nothing written */
  }
}

static uint64_t rng = 0x9E3779B97F4A7C15ull;
static double urand(void)
{
  rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
  return (double)((rng * 2685821657736338717ull) >> 11) / 9007199254740992.0;
}

static void on_demand_never_behind_prefetch(void **state)
{
  (void)state;
  struct sched_state s;
  struct jobq_job v[40];
  for (int trial = 0; trial < 5000; trial++) {
    sched_state_init(&s, 1 + (int)(urand() * 8));
    forecast(&s, urand() * 200);
    s.now = T0 + urand() * 60 * 900;
    s.busy_prefetch = (int)(urand() * s.slots);
    s.busy_on_demand = (int)(urand() * (s.slots - s.busy_prefetch));
    s.age_s = urand() < 0.5 ? SCHED_AGE_S : 60;
    sched_observe_service(&s, "ct-bone", 10 + urand() * 600);
    size_t n = 1 + (size_t)(urand() * 39), nod = 0;
    for (size_t i = 0; i < n; i++) {
      int od = urand() < 0.2;
      nod += od;
      v[i] = job((int64_t)i + 1, od ? JOBQ_ON_DEMAND : JOBQ_AUTO, s.now - urand() * 86400, urand() < 0.5 ? "ct-bone" : "mr-brain");
    }
    for (int pol = 0; pol < 3; pol++) {
      s.policy = (enum sched_policy)pol;
      int k = sched_pick(&s, v, n);
      if (pol == SCHED_POL_FIFO) { assert_true(k >= 0); continue; }   /* the baseline: any class */
      if (nod) {
        /* an on-demand job is always started, before any prefetch, and it is the oldest one */
        assert_true(k >= 0);
        assert_int_equal(v[k].cls, JOBQ_ON_DEMAND);
        for (size_t i = 0; i < n; i++)
          if (v[i].cls == JOBQ_ON_DEMAND) assert_true(v[i].created_at >= v[k].created_at);
      }
    }
  }
}

static void aging_no_starvation(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 2);
  s.step0 = T0;
  s.nsteps = SCHED_STEPS;
  s.od_share = OD;
  for (int i = 0; i < SCHED_STEPS; i++) { s.peak[i] = 1; s.upper[i] = 1e4 / OD; }   /* a peak that never ends: r = W - 1 */
  s.now = T0 + 40 * 3600;
  assert_int_equal(sched_reserve(&s, s.now), 1);
  s.busy_prefetch = 1;                  /* the one unreserved slot is taken by a long prefetch job */
  struct jobq_job young = job(1, JOBQ_AUTO, s.now - 3600, "ct-bone");
  struct jobq_job old = job(2, JOBQ_AUTO, s.now - SCHED_AGE_S - 1, "ct-bone");
  assert_int_equal(sched_pick(&s, &young, 1), -1);
  struct jobq_job v[2] = {young, old};
  assert_int_equal(sched_pick(&s, v, 2), 1);
  /* a queue walked through time: every prefetch job starts within age_s of being queued, even
   * with the whole pool reserved, as long as the slots free up (one job per 10 minutes here) */
  static struct jobq_job q[512];
  size_t n = 0;
  long picked = 0;
  double worst = 0;
  for (double t = T0; t < T0 + SCHED_STEPS * 900; t += 600) {   /* inside the forecast: all peak */
    assert_int_equal(sched_reserve(&s, t), 1);
    s.now = t;
    if (n < 512) q[n] = job((int64_t)n + 100, JOBQ_AUTO, t, "ct-bone"), n++;
    int k = sched_pick(&s, q, n);
    if (k >= 0) {
      double wait = t - q[k].created_at;
      if (wait > worst) worst = wait;
      q[k] = q[--n];
      picked++;
    }
  }
  assert_true(worst <= SCHED_AGE_S + 600);
  assert_true(picked >= SCHED_STEPS * 900 / 600 - SCHED_AGE_S / 600 - 1);   /* all but the last 12 h's */
}

static void fifo_and_priority(void **state)
{
  (void)state;
  struct sched_state s;
  sched_state_init(&s, 2);
  struct jobq_job v[3] = {job(1, JOBQ_AUTO, 100, "ct-bone"), job(2, JOBQ_ON_DEMAND, 200, "ct-bone"),
                          job(3, JOBQ_ON_DEMAND, 150, "ct-bone")};
  s.policy = SCHED_POL_FIFO;
  assert_int_equal(sched_pick(&s, v, 3), 0);
  s.policy = SCHED_POL_PRIORITY;
  assert_int_equal(sched_pick(&s, v, 3), 2);
  assert_int_equal(sched_pick(NULL, v, 3), 2);     /* no state: the priority order */
  s.policy = SCHED_POL_PEAK;
  assert_int_equal(sched_pick(&s, v, 3), 2);
  assert_int_equal(sched_pick(&s, v, 0), -1);
  struct jobq_job t[2] = {job(8, JOBQ_AUTO, 100, "ct-bone"), job(7, JOBQ_AUTO, 100, "ct-bone")};
  s.policy = SCHED_POL_FIFO;
  assert_int_equal(sched_pick(&s, t, 2), 1);       /* equal times: the lower id */
}

/* The scheduler's clock: the virtual mapping (pure), --clock-start's forms and refusals, and a
 * job's real queue time read on a virtual clock. */
static void clock_mapping(void **state)
{
  (void)state;
  struct clk c;
  clk_init(&c, 1000, 0, 1);                       /* no start: the real clock */
  assert_true(clk_map(&c, 1234.5) == 1234.5);
  clk_init(&c, 1000, 1766300400, 60);             /* 2025-12-21T07:00:00Z at real 1000, 60x */
  assert_true(clk_map(&c, 1000) == 1766300400);
  assert_true(clk_map(&c, 1015) == 1766300400 + 900);   /* 15 s real = 15 min */
  assert_true(clk_unmap(&c, 1766300400 + 3600) == 1060);
  clk_init(&c, 1000, 0, 0);                       /* a speed <= 0 is 1 */
  assert_true(c.speed == 1);
  double t;
  assert_int_equal(clk_parse_start("", &t), 0);
  assert_true(t == 0);
  assert_int_equal(clk_parse_start("1766300400", &t), 0);
  assert_true(t == 1766300400);
  assert_int_equal(clk_parse_start("1766300400.25", &t), 0);
  assert_true(t == 1766300400.25);
  assert_int_equal(clk_parse_start("2025-12-21T07:00:00Z", &t), 0);
  assert_true(t == 1766300400);
  assert_int_equal(clk_parse_start("2025-12-21T08:00:00+01:00", &t), 0);
  assert_true(t == 1766300400);
  assert_int_equal(clk_parse_start("2025-12-21T02:00-05:00", &t), 0);
  assert_true(t == 1766300400);
  assert_int_equal(clk_parse_start("2025-12-21 07:00:00.5Z", &t), 0);
  assert_true(t == 1766300400.5);
  const char *bad[] = {"2025-12-21T07:00:00", "2025-13-01T00:00Z", "2025-12-21", "tomorrow", "-5", "2025-12-21T07:00Zx"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) assert_int_equal(clk_parse_start(bad[i], &t), TP_EINVAL);
  /* a job queued 10 real seconds before now on a 60x clock waited 10 scheduler minutes */
  struct sched_state s;
  sched_state_init(&s, 2);
  clk_init(&s.clk, 1000, T0, 60);
  s.now = clk_map(&s.clk, 1100);
  struct jobq_job j = job(1, JOBQ_AUTO, 1090, "ct-bone");
  s.age_s = 600;                                  /* aged at exactly 10 scheduler minutes */
  s.step0 = T0;
  s.nsteps = SCHED_STEPS;
  for (int i = 0; i < SCHED_STEPS; i++) { s.peak[i] = 1; s.upper[i] = 1e4 / OD; }
  s.od_share = OD;
  s.busy_prefetch = 1;                            /* r = 1 of 2 and one prefetch running: only aging admits */
  assert_int_equal(sched_pick(&s, &j, 1), 0);
  j.created_at = 1091;                            /* 9 minutes: not aged, held */
  assert_int_equal(sched_pick(&s, &j, 1), -1);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(reservation_formula),
    cmocka_unit_test(service_means),
    cmocka_unit_test(prefetch_load_caps_reservation),
    cmocka_unit_test(behind_releases_reservation),
    cmocka_unit_test(prefetch_within_w_minus_r),
    cmocka_unit_test(least_slack_first),
    cmocka_unit_test(urgency_and_requested_time),
    cmocka_unit_test(dicom_requested_time),
    cmocka_unit_test(on_demand_never_behind_prefetch),
    cmocka_unit_test(aging_no_starvation),
    cmocka_unit_test(fifo_and_priority),
    cmocka_unit_test(clock_mapping),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
