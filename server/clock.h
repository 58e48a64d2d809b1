/* clock: the scheduler's one clock. Real time, or a virtual time that starts at a given instant
 * and runs K times faster than real time (--clock-start, --clock-speed), so that a day of call
 * peaks can be replayed in minutes. Everything the scheduler decides (the current 15-minute bin,
 * the next peak, deadlines, the age of a queued job) reads this clock; job run times stay real.
 * A compressed replay is therefore a K-times load test, not the same day (docs/scheduler.md).
 *
 * The mapping is a pure function (clk_map) so that tests need no sleeping; clk_now reads the
 * real clock once and maps it. Plain data: no allocation; safe from any thread once set up. */
#ifndef CLOCK_H
#define CLOCK_H

struct clk {
  double real0;      /* real Unix time the clock was started at */
  double virt0;      /* the virtual time at real0 (= real0 for a real clock) */
  double speed;      /* virtual seconds per real second (1: real time) */
};

/* Sets the clock up at real time real_now: virtual start virt_start (<= 0: real_now, i.e. no
 * jump) and speed (> 0; 1 with virt_start <= 0 is the plain real clock). */
void clk_init(struct clk *c, double real_now, double virt_start, double speed);
/* The virtual time of real time t: virt0 + speed * (t - real0). Pure. */
double clk_map(const struct clk *c, double real_t);
/* The real time at which the virtual time v comes: real0 + (v - virt0) / speed. Pure. */
double clk_unmap(const struct clk *c, double virt_t);
/* The real time now (gettimeofday, Unix s). */
double clk_real_now(void);
/* The virtual time now. */
double clk_now(const struct clk *c);
/* Parses --clock-start: "" (none: 0 in *out), Unix seconds ("1766563200" or with a fraction),
 * or ISO 8601 "YYYY-MM-DDTHH:MM[:SS[.frac]]" followed by "Z" or "+HH:MM" / "-HH:MM" (a time
 * without a zone is refused: the zone would be a guess). 0 or TP_EINVAL. */
int clk_parse_start(const char *s, double *out);

#endif
