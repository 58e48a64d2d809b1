/* server_schedsim: a discrete-event simulation of days of studies and result requests against
 * the server's own scheduler (sched.c), call-peak model (peak.c) and clock types, linked from
 * the server's module objects: the decisions simulated are the ones tetrapacsd makes. No real
 * workers: a job's run time is drawn from the given (or measured) service times.
 *
 * Scenario (all drawn up front from --seed, so every policy sees the same days): the day profile
 * of docs/scheduler.md ("The day profile"), an assumption written out in the tables below:
 *   - study arrivals: --studies per weekday, by class (emergency, inpatient, outpatient), each
 *     with its share of the day, its arrivals per local hour, its volume on Saturday and Sunday
 *     and its CT share (CT: profile ct-bone, MR: mr-brain; --ct-share F overrides every class's);
 *   - each study's job is queued (class auto) when it arrives (the series is stable);
 *   - a share --never of studies is never requested; the others' first request follows the
 *     class: emergency minutes after the study, inpatient the same day or (after 15 h) the next
 *     morning's rounds, outpatient the next working morning's reading lists, some the same day,
 *     some at a requested time (surgical planning); a request for a result not ready raises the
 *     job to on-demand (as GET .../mask does) and waits for it;
 *   - a share --prior-share of first requests also asks for a prior of the same patient whose
 *     result was never computed (never prefetched): a new on-demand job at that time;
 *   - service times: lognormal around --service means (cv --service-cv), or drawn from
 *     --service-file (lines "profile seconds", e.g. the server's finished jobs).
 * The pool is W slots (--slots); a claim is what pool.c does: the candidates (queued jobs, the
 * on-demand ones and the oldest, then the newest, at most 256, as jobq_claim hands them) go to sched_pick
 * with a state filled as the server fills it (busy slots by class, the forecast of the model,
 * measured mean service per profile, od_share = the share of first requests that missed). Claims
 * are tried after every event and every 60 s. The model learns from the simulated calls at every
 * 15-minute step. Day 0 warms up; the figures are over days 1.. (--days in all); the run then
 * continues until every job is done (at most 3 more days), so lost and unfinished are counted;
 * with --window and --stop-served it ends as the live replay does: past the window's end, once
 * every request of the window is served and every job queued (the jobs not done are unfinished,
 * those past their deadline deadline misses).
 *
 * Prints a summary, or with --json one object: policy, seed, slots, hit_rate, peak_hit_rate,
 * p50/p95/p99_peak_s (latency of first requests in peak bins that found no result: from the
 * request to the result), p95_peak_all_s (all first requests in peak bins, hits as 0),
 * service_s (mean run time), lost, unfinished, deadline_misses, prefetched_never_requested,
 * max_prefetch_wait_s, od_share_peak and reserved_peak (their means over the peak steps),
 * behind_peak (the share of peak steps with prefetch behind its target: sched_behind),
 * utilisation (96 bins: busy slot share, measured days), the calls per bin against the model's
 * weekday mean and upper (for the plot), and counts. */
#include "../../server/clock.h"  /* the server's modules (tools get the worker's include paths) */
#include "../../server/peak.h"
#include "../../server/sched.h"
#include "tp_err.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- the scenario ---- */

struct opts {
  enum sched_policy policy;
  unsigned long long seed;
  int slots, days, json;
  int no_tags;                /* --no-tags: the studies carry no urgency or requested time */
  double studies, ct_share, never, prior_share, cv, beta, svc_ct, svc_mr, od_fixed;
  double qdelay;              /* --queue-delay S: from a study's arrival to its job in the queue */
  double hit_target;          /* --hit-target F: the scheduler's hit_target (sched.h); < 0: its default */
  double default_svc;         /* --default-service S: the expected run time before any is measured */
  const char *service_file;
  const char *events;         /* write the scenario's arrivals and requests to this file */
  double w0, w1;              /* --window H0-H1: only day 1's studies arriving in [H0, H1) local (w1 > w0) */
  const char *start;          /* ISO 8601: the local midnight day 0 begins */
  char tz[64];
  int stop_served;            /* --stop-served: with --window, end as the live replay does (below) */
};

static uint64_t rng;
static double urand(void)
{
  rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
  return ((double)((rng * 2685821657736338717ull) >> 11) + 0.5) / 9007199254740992.0;
}
static double nrand(void) { return sqrt(-2 * log(urand())) * cos(2 * M_PI * urand()); }

/* The day profile (docs/scheduler.md, "The day profile": an assumption, with its reasoning
 * there). Three classes of studies; per class its share of a weekday's studies, its arrivals per
 * local hour (percent of the class's day, sum 100), its volume on Saturday and on Sunday (x the
 * weekday's) and its CT share. */
enum { C_ED, C_IP, C_OP, NCLASS };
static const char *const class_name[NCLASS] = {"emergency", "inpatient", "outpatient"};
static const double class_share[NCLASS] = {0.25, 0.30, 0.45};
static const double class_sat[NCLASS] = {1.0, 0.6, 0.1}, class_sun[NCLASS] = {1.0, 0.5, 0.0};
static const double class_ct[NCLASS] = {0.85, 0.60, 0.45};
static const double class_pct[NCLASS][24] = {
  /* emergency: around the clock, busier by day and in the evening */
  {2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 2.5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5, 5},
  /* inpatient: the wards' day, a few at night */
  {0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 4, 8, 8, 8, 8, 8, 8, 8, 8, 8, 8, 4, 4, 1.125, 1.125, 1.125, 1.125},
  /* outpatient: the scheduled lists, 7-19 h */
  {0, 0, 0, 0, 0, 0, 0, 5, 9, 9, 9, 9, 9, 9, 9, 9, 9, 9, 5, 0, 0, 0, 0, 0},
};
/* First requests (seconds): emergency at arrival + ED_MIN + exp(ED_MEAN) (read in minutes);
 * inpatient before IP_LATE_H local the same day at arrival + IP_MIN + exp(IP_MEAN), later ones
 * the next morning at ROUNDS_H + exp(ROUNDS_MEAN); outpatient: OP_PLAN of them at a requested
 * time (surgical planning: the next working day, uniform over 8-16 h), OP_SAME the same day at
 * arrival + OP_MIN + exp(OP_MEAN) (if that is before 18 h), the rest the next working day at
 * 8 h + exp(READ_MEAN) (the reading lists). */
#define ED_MIN 300.0
#define ED_MEAN 600.0
#define IP_LATE_H 15.0
#define IP_MIN 1800.0
#define IP_MEAN 5400.0
#define ROUNDS_H 7.5
#define ROUNDS_MEAN 3600.0
#define OP_PLAN 0.10
#define OP_SAME 0.30
#define OP_MIN 3600.0
#define OP_MEAN 7200.0
#define READ_MEAN 5400.0

struct job {
  int64_t id;
  int ct;                    /* CT (ct-bone) or MR (mr-brain) */
  int cls;                   /* C_ED, C_IP, C_OP */
  int prior;                 /* a prior: never prefetched, queued on-demand by its request */
  double arrive, request;    /* request < 0: never requested */
  double queued_at;          /* its job reached the queue (arrive + --queue-delay) */
  int urg;                   /* the urgency its DICOM carries (enum jobq_urgency) */
  double wanted;             /* its requested time (0: none) */
  int op_kind;               /* outpatient: 0 the reading list, 1 a planned operation, 2 the same day */
  double service;            /* its run time */
  int state;                 /* 0 queued, 1 running, 2 done */
  int od;                    /* raised to on-demand by a request */
  int ran_od;                /* its class when it was started (the busy count it holds) */
  double start, done, deadline;
  int slot;
};

/* The tags a study's DICOM carries, as the site's RIS writes them (docs/scheduler.md, "The
 * day profile"): no random draw, so the days are the same with or without them. Emergency:
 * STAT. Inpatient: HIGH by day (wanted the same day), ROUTINE with the next morning's rounds
 * (ROUNDS_H) as its requested time after IP_LATE_H. Outpatient: ROUTINE with the clinic's
 * requested time: the operation's planning hour (the hour of the request), the same day's
 * clinic visit (arrival + OP_MIN), or the next working day's reading list (8 h). A never
 * requested study carries its class's tags too (the RIS does not know who will look). */
static void tag(struct job *j, double hour, double next_day, double next_wd)
{
  j->wanted = 0;
  if (j->cls == C_ED) { j->urg = JOBQ_URG_STAT; return; }
  if (j->cls == C_IP) {
    if (hour < IP_LATE_H) j->urg = JOBQ_URG_HIGH;
    else { j->urg = JOBQ_URG_ROUTINE; j->wanted = next_day + ROUNDS_H * 3600; }
    return;
  }
  j->urg = JOBQ_URG_ROUTINE;
  if (j->op_kind == 1) j->wanted = next_wd + floor((j->request - next_wd) / 3600) * 3600;
  else if (j->op_kind == 2) j->wanted = j->arrive + OP_MIN;
  else j->wanted = next_wd + 8 * 3600;
}

struct samples { int n[2]; double *v[2]; };

static int load_samples(const char *path, struct samples *s)
{
  FILE *f = fopen(path, "r");
  if (!f) return TP_EIO;
  char prof[64];
  double x;
  size_t cap[2] = {0, 0};
  while (fscanf(f, "%63s %lf", prof, &x) == 2) {
    int k = strncmp(prof, "ct", 2) == 0 ? 0 : 1;
    if (!(x > 0)) continue;
    if ((size_t)s->n[k] == cap[k]) {
      cap[k] = cap[k] ? cap[k] * 2 : 64;
      double *nv = realloc(s->v[k], cap[k] * sizeof *nv);
      if (!nv) { fclose(f); return TP_ENOMEM; }
      s->v[k] = nv;
    }
    s->v[k][s->n[k]++] = x;
  }
  fclose(f);
  return 0;
}

/* ---- the event queue: a binary heap on time ---- */

enum ev_type { EV_ARRIVE, EV_REQUEST, EV_DONE, EV_TICK, EV_STEP };
struct ev { double t; int type; long arg; long seq; };
static struct ev *heap;
static size_t hn, hcap;
static long hseq;

static int ev_less(const struct ev *a, const struct ev *b) { return a->t != b->t ? a->t < b->t : a->seq < b->seq; }
static void push(double t, int type, long arg)
{
  if (hn == hcap) {
    hcap = hcap ? hcap * 2 : 1024;
    heap = realloc(heap, hcap * sizeof *heap);
    if (!heap) { fprintf(stderr, "out of memory\n"); exit(3); }
  }
  size_t i = hn++;
  heap[i] = (struct ev){t, type, arg, hseq++};
  while (i && ev_less(&heap[i], &heap[(i - 1) / 2])) {
    struct ev x = heap[i]; heap[i] = heap[(i - 1) / 2]; heap[(i - 1) / 2] = x;
    i = (i - 1) / 2;
  }
}
static struct ev pop(void)
{
  struct ev top = heap[0];
  heap[0] = heap[--hn];
  size_t i = 0;
  for (;;) {
    size_t l = 2 * i + 1, r = l + 1, m = i;
    if (l < hn && ev_less(&heap[l], &heap[m])) m = l;
    if (r < hn && ev_less(&heap[r], &heap[m])) m = r;
    if (m == i) break;
    struct ev x = heap[i]; heap[i] = heap[m]; heap[m] = x;
    i = m;
  }
  return top;
}

static int cmp_double(const void *a, const void *b)
{
  double x = *(const double *)a, y = *(const double *)b;
  return x < y ? -1 : x > y;
}
static double pct(double *v, size_t n, double p)
{
  if (!n) return 0;
  qsort(v, n, sizeof *v, cmp_double);
  size_t k = (size_t)ceil(p * (double)n) - 1;
  return v[k >= n ? n - 1 : k];
}

/* ---- the run ---- */


static struct job *jobs;
static size_t njobs;
static struct jobq_job *cand;
static long *queued;          /* indices of queued jobs */
static size_t nq;

#define CAND_MAX 256   /* jobq_sqlite.c's CLAIM_MAX */

/* on-demand first, then created_at, id: the order jobq_claim's candidate query hands over */
static int cmp_cand(const void *a, const void *b)
{
  const struct jobq_job *x = a, *y = b;
  if (x->cls != y->cls) return x->cls == JOBQ_ON_DEMAND ? -1 : 1;
  if (x->created_at != y->created_at) return x->created_at < y->created_at ? -1 : 1;
  return x->id < y->id ? -1 : x->id > y->id;
}

static void usage(void)
{
  fprintf(stderr,
          "usage: server_schedsim [--policy peak-aware|fifo|priority] [--seed N] [--json] [--slots W]\n"
          "       [--days N] [--studies N] [--ct-share F] [--never F] [--prior-share F]\n"
          "       [--service ct-bone=S,mr-brain=S] [--service-cv F] [--service-file FILE] [--beta B]\n"
          "       [--od-share F (fixed; default: measured)] [--events FILE] [--window H0-H1]\n"
          "       [--tz ZONE] [--start ISO8601] [--queue-delay S] [--default-service S] [--no-tags]\n"
          "       [--hit-target F (0: prefetch never taken to be behind)] [--stop-served]\n"
          "--window H0-H1: day 1's studies arriving in [H0, H1) local and the earlier ones asked for in\n"
          "       it (queued at H0); --events FILE: write that scenario (arrive/request/prior T ID MOD)\n"
          "--stop-served: with --window, end past its end once its requests are served (the jobs left\n"
          "       are unfinished) instead of running every job to its end\n");
}

int main(int argc, char **argv)
{
  struct opts o = {SCHED_POL_PEAK, 1, 4, 3, 0, 0, 150, -1, 0.15, 0.03, 0.25, 1.5, 60, 150, -1, 0, -1, 120, NULL, NULL, 0, 0,
                   "2026-12-07T00:00:00+01:00", "Europe/Berlin", 0};
  for (int i = 1; i < argc; i++) {
    const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
    if (!strcmp(a, "--json")) { o.json = 1; continue; }
    if (!strcmp(a, "--no-tags")) { o.no_tags = 1; continue; }
    if (!strcmp(a, "--stop-served")) { o.stop_served = 1; continue; }
    if (!v) { usage(); return 2; }
    i++;
    if (!strcmp(a, "--policy")) { if (sched_policy_parse(v, &o.policy)) { usage(); return 2; } }
    else if (!strcmp(a, "--seed")) o.seed = strtoull(v, NULL, 10);
    else if (!strcmp(a, "--slots")) o.slots = atoi(v);
    else if (!strcmp(a, "--days")) o.days = atoi(v);
    else if (!strcmp(a, "--studies")) o.studies = atof(v);
    else if (!strcmp(a, "--ct-share")) o.ct_share = atof(v);
    else if (!strcmp(a, "--never")) o.never = atof(v);
    else if (!strcmp(a, "--prior-share")) o.prior_share = atof(v);
    else if (!strcmp(a, "--service-cv")) o.cv = atof(v);
    else if (!strcmp(a, "--service-file")) o.service_file = v;
    else if (!strcmp(a, "--beta")) o.beta = atof(v);
    else if (!strcmp(a, "--od-share")) o.od_fixed = atof(v);
    else if (!strcmp(a, "--queue-delay")) o.qdelay = atof(v);
    else if (!strcmp(a, "--hit-target")) o.hit_target = atof(v);
    else if (!strcmp(a, "--default-service")) o.default_svc = atof(v);
    else if (!strcmp(a, "--events")) o.events = v;
    else if (!strcmp(a, "--window")) { if (sscanf(v, "%lf-%lf", &o.w0, &o.w1) != 2 || o.w1 <= o.w0) { usage(); return 2; } }
    else if (!strcmp(a, "--tz")) snprintf(o.tz, sizeof o.tz, "%s", v);
    else if (!strcmp(a, "--start")) o.start = v;
    else if (!strcmp(a, "--service")) {
      const char *c = strstr(v, "ct-bone="), *m = strstr(v, "mr-brain=");
      if (c) o.svc_ct = atof(c + 8);
      if (m) o.svc_mr = atof(m + 9);
    } else { usage(); return 2; }
  }
  if (o.slots < 1 || o.days < 2 || o.studies <= 0 || o.svc_ct <= 0 || o.svc_mr <= 0) { usage(); return 2; }
  rng = 0x9E3779B97F4A7C15ull ^ (o.seed * 0xBF58476D1CE4E5B9ull);
  if (!rng) rng = 1;
  struct samples smp = {{0, 0}, {NULL, NULL}};
  if (o.service_file && load_samples(o.service_file, &smp)) {
    fprintf(stderr, "cannot read %s\n", o.service_file);
    return 2;
  }
  double t0;
  if (clk_parse_start(o.start, &t0) || t0 <= 0) { fprintf(stderr, "bad --start\n"); return 2; }

  struct peak_cfg pc;
  peak_cfg_defaults(&pc);
  snprintf(pc.tz, sizeof pc.tz, "%s", o.tz);
  pc.daily_calls = o.studies * (1 - o.never);
  struct peak_model *model;
  if (peak_new(&pc, NULL, &model)) { fprintf(stderr, "bad time zone or model settings\n"); return 2; }

  /* the days: local midnights from t0 */
  int ndays = o.days + 3;
  struct peak_day *day = calloc((size_t)ndays, sizeof *day);
  double t = t0 + 1;
  for (int d = 0; d < ndays; d++) {
    if (peak_day_of(&pc, t, &day[d])) return 2;
    t = day[d].end + 1;
  }
  double measure_from = day[1].start, arrivals_end = day[o.days - 1].end, horizon = day[ndays - 1].end;

  /* studies: Poisson arrivals per local hour of each day, by class */
  size_t cap = (size_t)(o.studies * o.days * 2 + 100);
  jobs = calloc(cap, sizeof *jobs);
  cand = malloc(256 * sizeof *cand);
  queued = malloc(cap * sizeof *queued);
  if (!jobs || !cand || !queued || !day) return 3;
  for (int d = 0; d < o.days; d++) {
    int wd = d + 1;   /* the next working day (a weekday) */
    while (wd < ndays - 1 && day[wd].type != PEAK_WEEKDAY) wd++;
    for (int c = 0; c < NCLASS; c++) {
      double vol = class_share[c] * (day[d].type == PEAK_WEEKDAY ? 1 : day[d].type == PEAK_SATURDAY ? class_sat[c] : class_sun[c]);
      for (int k = 0; k < day[d].nsteps; k++) {
        double lam = o.studies * vol * class_pct[c][day[d].bin[k] / 4] / 100 / 4 / PEAK_BIN_S;
        if (!(lam > 0)) continue;
        double a = day[d].start + k * PEAK_BIN_S;
        for (;;) {
          a += -log(urand()) / lam;
          if (a >= day[d].start + (k + 1) * PEAK_BIN_S || njobs + 2 > cap) break;
          struct job *j = &jobs[njobs];
          j->id = (int64_t)njobs + 1;
          j->arrive = a;
          j->cls = c;
          j->ct = urand() < (o.ct_share >= 0 ? o.ct_share : class_ct[c]);
          j->request = -1;
          double hour = day[d].bin[k] / 4.0 + (a - day[d].start - k * PEAK_BIN_S) / 3600.0;   /* local */
          if (urand() >= o.never) {
            if (c == C_ED) j->request = a + ED_MIN - ED_MEAN * log(urand());
            else if (c == C_IP)
              j->request = hour < IP_LATE_H ? a + IP_MIN - IP_MEAN * log(urand())
                                            : day[d + 1].start + ROUNDS_H * 3600 - ROUNDS_MEAN * log(urand());
            else {
              double u = urand(), same = a + OP_MIN - OP_MEAN * log(urand());
              if (u < OP_PLAN) { j->request = day[wd].start + (8 + 8 * urand()) * 3600; j->op_kind = 1; }
              else if (u < OP_PLAN + OP_SAME && same < day[d].start + 18 * 3600) { j->request = same; j->op_kind = 2; }
              else j->request = day[wd].start + 8 * 3600 - READ_MEAN * log(urand());
            }
          }
          if (!o.no_tags) tag(j, hour, day[d + 1].start, day[wd].start);
          j->slot = -1;
          push(a + o.qdelay, EV_ARRIVE, (long)njobs);
          if (j->request >= 0) push(j->request, EV_REQUEST, (long)njobs);
          njobs++;
          if (j->request >= 0 && urand() < o.prior_share) {   /* and a prior, never prefetched */
            struct job *pj = &jobs[njobs];
            *pj = *j;
            pj->id = (int64_t)njobs + 1;
            pj->prior = 1;
            pj->urg = JOBQ_URG_NONE;   /* an older study: its tags are long past */
            pj->wanted = 0;
            pj->arrive = pj->request;   /* its job is queued by the request */
            push(pj->request, EV_REQUEST, (long)njobs);
            njobs++;
          }
        }
      }
    }
  }
  for (size_t i = 0; i < njobs; i++) {   /* run times, drawn once the scenario is fixed */
    struct job *j = &jobs[i];
    int kind = j->ct ? 0 : 1;
    if (smp.n[kind]) j->service = smp.v[kind][(size_t)(urand() * smp.n[kind]) % (size_t)smp.n[kind]];
    else {
      double mean = j->ct ? o.svc_ct : o.svc_mr, s2 = log(1 + o.cv * o.cv);
      j->service = mean * exp(sqrt(s2) * nrand() - s2 / 2);
    }
  }

  /* a window of day 1 (the live replay's): its studies, and the earlier studies whose first
   * request falls in it, queued at its start (the backlog the night left, compressed: the jobs
   * that must be done before the window's requests); the other studies are dropped, and requests
   * after its end; the figures are over the window's requests */
  if (o.w1 > o.w0) {
    measure_from = day[1].start + o.w0 * 3600;   /* local hours (not on a daylight-saving day) */
    arrivals_end = day[1].start + o.w1 * 3600;
    hn = 0;
    size_t k = 0;
    for (size_t i = 0; i < njobs; i++) {
      struct job *j = &jobs[i];
      int backlog = !j->prior && j->arrive < measure_from && j->request >= measure_from && j->request < arrivals_end;
      if (!backlog && (j->arrive < measure_from || j->arrive >= arrivals_end)) continue;
      jobs[k] = *j;
      if (backlog) jobs[k].arrive = measure_from;
      jobs[k].id = (int64_t)k + 1;
      if (jobs[k].request >= arrivals_end) jobs[k].request = -1;
      if (!jobs[k].prior) push(jobs[k].arrive + o.qdelay, EV_ARRIVE, (long)k);
      if (jobs[k].request >= 0) push(jobs[k].request, EV_REQUEST, (long)k);
      k++;
    }
    njobs = k;
  }
  if (o.events) {
    FILE *f = fopen(o.events, "w");
    if (!f) { fprintf(stderr, "cannot write %s\n", o.events); return 2; }
    /* arrive: a study pushed at T (with its urgency and requested time); request: its first request at T; prior: a request at T for a
     * prior of that study's patient, stored before and never prefetched */
    for (size_t i = 0; i < njobs; i++) {
      const char *mod = jobs[i].ct ? "CT" : "MR";
      if (!jobs[i].prior)   /* and its tags: urgency ("-" none) and requested time (0 none) */
        fprintf(f, "arrive %.3f %lld %s %s %.0f\n", jobs[i].arrive, (long long)jobs[i].id, mod,
                jobs[i].urg ? jobq_urgency_name((enum jobq_urgency)jobs[i].urg) : "-", jobs[i].wanted);
      if (jobs[i].request >= 0)
        fprintf(f, "%s %.3f %lld %s\n", jobs[i].prior ? "prior" : "request", jobs[i].request, (long long)jobs[i].id, mod);
    }
    fclose(f);
  }

  struct sched_state st;
  sched_state_init(&st, o.slots);
  st.policy = o.policy;
  st.beta = o.beta;
  clk_init(&st.clk, t0, t0, 1);
  st.default_service_s = o.default_svc;   /* the server's until its first job ends (120 s) */
  if (o.od_fixed >= 0) st.od_share = o.od_fixed;
  if (o.hit_target >= 0) st.hit_target = o.hit_target;
  long *slot_job = malloc((size_t)o.slots * sizeof *slot_job);
  for (int i = 0; i < o.slots; i++) slot_job[i] = -1;
  double *busy = calloc(PEAK_BINS, sizeof *busy);   /* slot-seconds per local bin, measured days */
  double busy_days[PEAK_BINS] = {0};
  double observed[PEAK_BINS] = {0};   /* first requests per local bin, measured days */
  double od_peak = 0, r_peak = 0;     /* sums over the measured peak steps */
  long behind_peak = 0;               /* measured peak steps with prefetch behind (sched_behind) */
  long n_peak_steps = 0;
  struct peak_call *calls = NULL;
  size_t ncalls = 0, callcap = 0;
  long requests = 0, hits = 0, preq = 0, phits = 0, misses_all = 0, first_all = 0;
  long deadline_misses = 0, never_req_done = 0, lost = 0, unfinished = 0, prior_req = 0, preq_pf = 0;
  long unserved = 0;   /* measured first requests whose result is not done yet */
  long preq_c[NCLASS] = {0}, phits_c[NCLASS] = {0};   /* peak first requests by class (not priors) */
  double max_result = 0;   /* the longest time from a study's arrival to its result */
  double *lat = malloc(cap * sizeof *lat), *lat_all = malloc(cap * sizeof *lat_all);
  size_t nlat = 0, nlat_all = 0;
  double svc_sum = 0, max_wait = 0;
  long svc_n = 0;
  unsigned char *is_peak_req = calloc(cap, 1);
  for (double s = day[0].start; s < horizon; s += PEAK_BIN_S) push(s, EV_STEP, 0);
  push(day[0].start, EV_TICK, 0);

  /* the peak flag of a time, by its local day and bin */
  #define PEAK_AT(tt, out) do { int di_ = 0; while (di_ < ndays - 1 && (tt) >= day[di_].end) di_++; \
    long k_ = (long)(((tt) - day[di_].start) / PEAK_BIN_S); if (k_ < 0) k_ = 0; if (k_ >= day[di_].nsteps) k_ = day[di_].nsteps - 1; \
    (out) = peak_is_peak(model, day[di_].type, day[di_].bin[k_]); } while (0)

  size_t done_n = 0, arrived = 0;
  double t_stop = horizon;   /* where the run ended: the live replay's length is (t_stop - measure_from) / K */
  while (hn) {
    struct ev e = pop();
    if (e.t > horizon) break;
    /* --stop-served: the live replay's end (tests/load/replay without --drain): past the window's
     * end, every request of it served and every job queued; the jobs not done are unfinished */
    if (o.stop_served && e.t > arrivals_end && !unserved && arrived == njobs) { t_stop = e.t; break; }
    double now = e.t;
    t_stop = now;
    if (e.type == EV_TICK) {
      if (done_n == njobs && now > arrivals_end) continue;
      push(now + 60, EV_TICK, 0);
    }
    if (e.type == EV_STEP) {
      /* the server's periodic model update: the calls since the last step, then the forecast */
      if (peak_observe(model, calls, ncalls, now)) return 2;
      ncalls = 0;
      if (peak_forecast(model, now, SCHED_STEPS, &st.step0, NULL, st.upper, st.peak)) return 2;
      st.nsteps = SCHED_STEPS;
      st.step_s = PEAK_BIN_S;
      /* utilisation of the step that ends now; od_share and the reservation in peak steps */
      if (now >= measure_from && now < arrivals_end) {
        int pk;
        PEAK_AT(now, pk);
        if (pk) { od_peak += st.od_share; r_peak += sched_reserve(&st, now); behind_peak += sched_behind(&st); n_peak_steps++; }
      }
      if (now > measure_from && now <= arrivals_end) {
        int di = 0;
        double pt = now - 1;
        while (di < ndays - 1 && pt >= day[di].end) di++;
        long k = (long)((pt - day[di].start) / PEAK_BIN_S);
        if (k >= 0 && k < day[di].nsteps) busy_days[day[di].bin[k]] += 1;
      }
      continue;
    }
    if (e.type == EV_ARRIVE) {
      struct job *j = &jobs[e.arg];
      struct jobq_job jj;
      memset(&jj, 0, sizeof jj);
      j->queued_at = now;
      jj.created_at = now;   /* no tags: the figure's deadline is the next peak, whatever the tags */
      j->deadline = sched_deadline(&st, &jj);
      sched_observe_prefetch(&st, now, sched_service(&st, j->ct ? "ct-bone" : "mr-brain"));
      queued[nq++] = e.arg;
      arrived++;
    } else if (e.type == EV_REQUEST) {
      struct job *j = &jobs[e.arg];
      if (j->prior) {   /* a prior's job is queued by its request, on demand */
        j->queued_at = now;
        queued[nq++] = e.arg;
        arrived++;
        if (now >= measure_from && now < arrivals_end) prior_req++;
      }
      if (ncalls == callcap) {
        callcap = callcap ? callcap * 2 : 1024;
        calls = realloc(calls, callcap * sizeof *calls);
        if (!calls) return 3;
      }
      calls[ncalls].at = now;
      calls[ncalls].key = (uint64_t)j->id;
      ncalls++;
      int measured = now >= measure_from && now < arrivals_end;
      if (measured) {   /* the observed calls per local bin, for the plot against the model */
        int di = 0;
        while (di < ndays - 1 && now >= day[di].end) di++;
        long kk = (long)((now - day[di].start) / PEAK_BIN_S);
        if (kk >= 0 && kk < day[di].nsteps) observed[day[di].bin[kk]] += 1;
      }
      int pk;
      PEAK_AT(now, pk);
      first_all++;
      if (j->state != 2) {
        misses_all++;
        j->od = 1;   /* raised: on-demand from now on */
      }
      /* od_share as the server measures it: the share of recent first requests that found no
       * result (an exponential mean over about the last OD_WINDOW requests) */
      if (o.od_fixed < 0) sched_observe_call(&st, j->state != 2);
      if (measured) {
        requests++;
        if (pk) preq++;
        if (pk && !j->prior) { preq_pf++; preq_c[j->cls]++; if (j->state == 2) phits_c[j->cls]++; }
        if (j->state == 2) { hits++; if (pk) phits++; if (pk) lat_all[nlat_all++] = 0; }
        else { is_peak_req[e.arg] = (unsigned char)(pk ? 2 : 1); unserved++; }   /* latency known when done */
      }
    } else if (e.type == EV_DONE) {
      struct job *j = &jobs[e.arg];
      j->state = 2;
      j->done = now;
      done_n++;
      slot_job[j->slot] = -1;
      if (j->ran_od) st.busy_on_demand--;
      else st.busy_prefetch--;
      sched_observe_service(&st, j->ct ? "ct-bone" : "mr-brain", j->service);
      svc_sum += j->service;
      svc_n++;
      if (is_peak_req[e.arg]) {
        unserved--;
        double l = now - j->request;
        if (is_peak_req[e.arg] == 2) { lat[nlat++] = l; lat_all[nlat_all++] = l; }
      }
      if (!j->prior && now - j->arrive > max_result) max_result = now - j->arrive;
      if (!j->prior && j->arrive >= measure_from && j->arrive < arrivals_end) {
        if (now > j->deadline) deadline_misses++;
        if (j->request < 0) never_req_done++;
      }
    }
    /* claims: as the pool does, one per free slot while the scheduler picks one */
    for (int s = 0; s < o.slots; s++) {
      if (slot_job[s] >= 0) continue;
      if (!nq) break;
      size_t n = 0;
      static struct jobq_job *all;
      static size_t allcap;
      if (nq > allcap) { allcap = nq * 2; all = realloc(all, allcap * sizeof *all); if (!all) return 3; }
      for (size_t i = 0; i < nq; i++) {
        struct job *j = &jobs[queued[i]];
        struct jobq_job *c = &all[i];
        c->id = j->id;
        c->cls = j->od ? JOBQ_ON_DEMAND : JOBQ_AUTO;
        c->created_at = j->queued_at;
        c->urgency = (enum jobq_urgency)j->urg;
        c->wanted_at = j->wanted;
        strcpy(c->profile, j->ct ? "ct-bone" : "mr-brain");
      }
      qsort(all, nq, sizeof *all, cmp_cand);
      /* the candidates jobq_claim hands over (jobq_sqlite.c): all of them up to CAND_MAX, else
       * the on-demand ones and the oldest (CAND_MAX / 2), then the newest auto ones */
      if (nq <= CAND_MAX) n = nq;
      else {
        n = CAND_MAX / 2;
        for (size_t i = nq; i-- > n && n < CAND_MAX;)
          if (all[i].cls == JOBQ_AUTO) all[n++] = all[i];
      }
      memcpy(cand, all, n * sizeof *cand);
      st.now = now;
      int k = sched_pick(&st, cand, n);
      if (k < 0) break;
      long ji = (long)(cand[k].id - 1);
      struct job *j = &jobs[ji];
      for (size_t i = 0; i < nq; i++)
        if (queued[i] == ji) { queued[i] = queued[--nq]; break; }
      j->state = 1;
      j->start = now;
      j->slot = s;
      slot_job[s] = ji;
      j->ran_od = j->od;
      if (j->od) st.busy_on_demand++;
      else st.busy_prefetch++;
      if (!j->od && now - j->arrive > max_wait) max_wait = now - j->arrive;
      push(now + j->service, EV_DONE, ji);
      /* busy slot-seconds by local bin (measured days) */
      for (double a = now; a < now + j->service;) {
        int di = 0;
        while (di < ndays - 1 && a >= day[di].end) di++;
        long kk = (long)((a - day[di].start) / PEAK_BIN_S);
        if (kk < 0) kk = 0;
        if (kk >= day[di].nsteps) kk = day[di].nsteps - 1;
        double bend = day[di].start + (kk + 1) * PEAK_BIN_S, b = bend < now + j->service ? bend : now + j->service;
        if (a >= measure_from && a < arrivals_end) busy[day[di].bin[kk]] += b - a;
        a = b;
      }
    }
  }
  for (size_t i = 0; i < njobs; i++) {
    if (jobs[i].state != 2) unfinished++;
    if (jobs[i].state == 2 && jobs[i].done < jobs[i].arrive) lost++;   /* never: a bookkeeping check */
  }
  lost += (long)njobs - (long)arrived;   /* a study whose job never reached the queue */
  if (o.stop_served)   /* a window's study not done at the end whose deadline has passed */
    for (size_t i = 0; i < njobs; i++)
      if (jobs[i].state != 2 && !jobs[i].prior && jobs[i].arrive >= measure_from && jobs[i].arrive < arrivals_end &&
          jobs[i].deadline < arrivals_end)
        deadline_misses++;

  double *lcopy = malloc((nlat + 1) * sizeof *lcopy);
  memcpy(lcopy, lat, nlat * sizeof *lat);
  double p50 = pct(lcopy, nlat, 0.50), p95 = pct(lcopy, nlat, 0.95), p99 = pct(lcopy, nlat, 0.99);
  double p95all = pct(lat_all, nlat_all, 0.95);
  double hit = requests ? (double)hits / requests : 1, phit = preq ? (double)phits / preq : 1;
  double svc = svc_n ? svc_sum / svc_n : 0;
  if (o.json) {
    printf("{\"policy\":\"%s\",\"seed\":%llu,\"slots\":%d,\"studies_per_day\":%g,\"jobs\":%zu,"
           "\"requests\":%ld,\"hit_rate\":%.4f,\"peak_requests\":%ld,\"peak_hit_rate\":%.4f,"
           "\"p50_peak_s\":%.1f,\"p95_peak_s\":%.1f,\"p99_peak_s\":%.1f,\"p95_peak_all_s\":%.1f,"
           "\"service_s\":%.1f,\"lost\":%ld,\"unfinished\":%ld,\"deadline_misses\":%ld,"
           "\"prefetched_never_requested\":%ld,\"max_prefetch_wait_s\":%.0f,\"od_share_peak\":%.3f,"
           "\"reserved_peak\":%.2f,\"behind_peak\":%.3f,\"prior_requests\":%ld,\"peak_requests_prefetched\":%ld,"
           "\"peak_hit_rate_prefetched\":%.4f,\"max_result_s\":%.0f,\"end_s\":%.0f,\"utilisation\":[",
           sched_policy_name(o.policy), o.seed, o.slots, o.studies, njobs, requests, hit, preq, phit, p50, p95, p99,
           p95all, svc, lost, unfinished, deadline_misses, never_req_done, max_wait,
           n_peak_steps ? od_peak / n_peak_steps : 0, n_peak_steps ? r_peak / n_peak_steps : 0,
           n_peak_steps ? (double)behind_peak / n_peak_steps : 0, prior_req, preq_pf,
           preq_pf ? (double)phits / preq_pf : 1, max_result, t_stop - measure_from);
    for (int b = 0; b < PEAK_BINS; b++)
      printf("%s%.3f", b ? "," : "", busy_days[b] > 0 ? busy[b] / (busy_days[b] * o.slots * PEAK_BIN_S) : 0);
    /* the weekday model at the end against the calls observed per measured day */
    printf("],\"peak_by_class\":{");
    for (int c = 0; c < NCLASS; c++)
      printf("%s\"%s\":{\"requests\":%ld,\"hit_rate\":%.4f}", c ? "," : "", class_name[c], preq_c[c],
             preq_c[c] ? (double)phits_c[c] / preq_c[c] : 1);
    printf("},\"calls_per_bin\":[");
    for (int b = 0; b < PEAK_BINS; b++) printf("%s%.2f", b ? "," : "", observed[b] / (o.days - 1));
    printf("],\"model_mean\":[");
    for (int b = 0; b < PEAK_BINS; b++) printf("%s%.2f", b ? "," : "", peak_mean(model, PEAK_WEEKDAY, b));
    printf("],\"model_upper\":[");
    for (int b = 0; b < PEAK_BINS; b++) printf("%s%.2f", b ? "," : "", peak_upper(model, PEAK_WEEKDAY, b));
    printf("],\"peak_bins\":[");
    for (int b = 0; b < PEAK_BINS; b++) printf("%s%d", b ? "," : "", peak_is_peak(model, PEAK_WEEKDAY, b));
    printf("]}\n");
  } else {
    printf("policy %s seed %llu slots %d studies/day %g jobs %zu\n", sched_policy_name(o.policy), o.seed, o.slots,
           o.studies, njobs);
    printf("hit rate %.3f (%ld requests), in peak %.3f (%ld)\n", hit, requests, phit, preq);
    printf("peak latency of misses p50 %.0f s p95 %.0f s p99 %.0f s (service %.0f s)\n", p50, p95, p99, svc);
    printf("lost %ld unfinished %ld deadline misses %ld prefetched never requested %ld max prefetch wait %.0f s\n",
           lost, unfinished, deadline_misses, never_req_done, max_wait);
    printf("utilisation by hour:");
    for (int h = 0; h < 24; h++) {
      double u = 0, n = 0;
      for (int b = h * 4; b < h * 4 + 4; b++) if (busy_days[b] > 0) { u += busy[b] / (busy_days[b] * o.slots * PEAK_BIN_S); n++; }
      printf(" %02d:%.2f", h, n ? u / n : 0);
    }
    printf("\n");
  }
  peak_free(model);
  return 0;
}
