/* fwe: the fuzzy-entropy criteria of fwe.h, maximised exhaustively.
 *
 * DESIGN. Every class's membership is 1, 0, or one S-shaped transition between two of the
 * parameters, so each class sum splits into a run where mu = 1 (a prefix or suffix sum) and at most
 * two transition runs, each fixed by a pair (lo, hi) alone: dark and the left half of medium by
 * (a, b), the right half of medium and bright by (b, c). The transition sums of every pair are
 * tabulated once (O(L^3 / 6) for L = 256: 2.8 M terms), after which a triple costs O(1) and the
 * whole search over the C(L, 3) triples is exhaustive, not a heuristic (the paper and Cheng use a
 * search over the same space; exhaustive is affordable at 256 bins). */
#include "fwe.h"

#include <float.h>
#include <math.h>
#include <stdlib.h>

#include "tp_err.h"

/* the four sums of one class over a run of bins: P = sum q, E = sum q ln q, G = sum mu q,
 * F = sum mu q ln q, with q = p mu (fwe.h's criteria need nothing else) */
struct sums {
  double P, E, G, F;
};

static void add(struct sums *s, double p, double mu)
{
  double q = p * mu;
  if (!(q > 0)) return;
  double ql = q * log(q);
  s->P += q;
  s->E += ql;
  s->G += mu * q;
  s->F += mu * ql;
}

static void acc(struct sums *d, const struct sums *s)
{
  d->P += s->P;
  d->E += s->E;
  d->G += s->G;
  d->F += s->F;
}

/* Zadeh's S-function rising from 0 at lo to 1 at hi, 0.5 at the midpoint */
static double sfun(int k, int lo, int hi)
{
  if (k <= lo) return 0;
  if (k >= hi) return 1;
  double t = (double)(k - lo) / (hi - lo);
  return t <= 0.5 ? 2 * t * t : 1 - 2 * (1 - t) * (1 - t);
}

/* one class's criterion term from its sums; -DBL_MAX when the class is empty */
static double term(const struct sums *s, enum fwe_crit crit)
{
  if (!(s->P > 0)) return -DBL_MAX;
  double lp = log(s->P);
  switch (crit) {
  case FWE_WEIGHTED: return -(s->F - s->G * lp) / s->P;   /* -sum mu r ln r, r = q / P */
  case FWE_UNWEIGHTED: return lp - s->E / s->P;           /* -sum r ln r */
  case FWE_CHENG: return -s->P * lp;                      /* -P ln P */
  }
  return -DBL_MAX;
}

int fwe_find(const double *p, int L, enum fwe_crit crit, int nclasses, struct fwe_result *r)
{
  if (!p || !r || (nclasses != 2 && nclasses != 3) || L < nclasses ||
      (crit != FWE_WEIGHTED && crit != FWE_UNWEIGHTED && crit != FWE_CHENG))
    return TP_EINVAL;
  double tot = 0;
  for (int k = 0; k < L; k++) {
    if (!(p[k] >= 0) || !isfinite(p[k])) return TP_EINVAL;
    tot += p[k];
  }
  if (!(tot > 0)) return TP_EEMPTY;
  int rc = TP_ENOMEM;
  double *h = malloc((size_t)L * sizeof *h);
  struct sums *pre = calloc((size_t)L + 1, sizeof *pre), *suf = calloc((size_t)L + 1, sizeof *suf);
  /* rise[lo L + hi], fall[...]: the runs k in [lo, hi) of mu = S(k; lo, hi) and of 1 - S */
  struct sums *rise = calloc((size_t)L * L, sizeof *rise), *fall = calloc((size_t)L * L, sizeof *fall);
  if (!h || !pre || !suf || !rise || !fall) goto fail;
  for (int k = 0; k < L; k++) h[k] = p[k] / tot;
  for (int k = 0; k < L; k++) { /* pre[k]: mu = 1 on bins < k; suf[k]: on bins >= k */
    pre[k + 1] = pre[k];
    add(&pre[k + 1], h[k], 1);
  }
  for (int k = L - 1; k >= 0; k--) {
    suf[k] = suf[k + 1];
    add(&suf[k], h[k], 1);
  }
  for (int lo = 0; lo < L; lo++)
    for (int hi = lo + 1; hi < L; hi++) {
      struct sums *u = &rise[(size_t)lo * L + hi], *d = &fall[(size_t)lo * L + hi];
      for (int k = lo; k < hi; k++) {
        double s = sfun(k, lo, hi);
        add(u, h[k], s);
        add(d, h[k], 1 - s);
      }
    }
  double best = -DBL_MAX;
  int ba = -1, bb = -1, bc = -1;
  if (nclasses == 2) {
    for (int a = 0; a < L; a++)
      for (int c = a + 1; c < L; c++) {
        struct sums dk = pre[a], br = suf[c];
        acc(&dk, &fall[(size_t)a * L + c]);
        acc(&br, &rise[(size_t)a * L + c]);
        double t0 = term(&dk, crit), t1 = term(&br, crit);
        if (t0 == -DBL_MAX || t1 == -DBL_MAX) continue;
        if (t0 + t1 > best) best = t0 + t1, ba = a, bc = c;
      }
    bb = ba >= 0 ? (ba + bc) / 2 : -1;
  } else {
    for (int a = 0; a < L; a++)
      for (int b = a + 1; b < L; b++) {
        struct sums dk = pre[a];
        acc(&dk, &fall[(size_t)a * L + b]);
        double td = term(&dk, crit);
        if (td == -DBL_MAX) continue;
        const struct sums *ml = &rise[(size_t)a * L + b];
        for (int c = b + 1; c < L; c++) {
          struct sums md = *ml, br = suf[c];
          acc(&md, &fall[(size_t)b * L + c]);
          acc(&br, &rise[(size_t)b * L + c]);
          double tm = term(&md, crit), tb = term(&br, crit);
          if (tm == -DBL_MAX || tb == -DBL_MAX) continue;
          if (td + tm + tb > best) best = td + tm + tb, ba = a, bb = b, bc = c;
        }
      }
  }
  if (ba < 0) {
    rc = TP_EEMPTY;
    goto fail;
  }
  r->a = ba;
  r->b = bb;
  r->c = bc;
  r->score = best;
  r->t1 = nclasses == 2 ? (ba + bc) / 2.0 : (ba + bb) / 2.0;
  r->t2 = nclasses == 2 ? r->t1 : (bb + bc) / 2.0;
  rc = 0;
fail:
  free(h);
  free(pre);
  free(suf);
  free(rise);
  free(fall);
  return rc;
}
