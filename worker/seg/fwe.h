/* fwe: fuzzy-entropy thresholds on a histogram - the source paper's fuzzy weighted entropy
 * (eqs. 13-14, Table 15's a, b, c, T1, T2) and Cheng's maximum fuzzy entropy beside it - with
 * one threshold (2 classes) or two (3 classes), exhaustive over every integer (a, b, c).
 *
 * The fuzzy partition (bins k = 0..L-1, a < b < c bin indices), Zadeh's S-function
 * S(k; lo, hi) = 0 at lo, 2 t^2 up to the midpoint, 1 - 2 (1 - t)^2 after it, 1 at hi
 * (t = (k - lo) / (hi - lo)):
 *   3 classes  dark mu_d = 1 - S(k; a, b), bright mu_b = S(k; b, c), medium mu_m = 1 - mu_d - mu_b
 *              (1 at b): T1 = (a + b) / 2 and T2 = (b + c) / 2, where mu_d and mu_b cross 0.5.
 *   2 classes  bright mu_b = S(k; a, c), dark 1 - mu_b, b = (a + c) / 2 = T1.
 * With P_j = sum_k p_k mu_j(k) (the probability of the fuzzy class, Zadeh) and r_jk = p_k mu_j(k) / P_j:
 *   FWE_WEIGHTED    sum_j -sum_k mu_j(k) r_jk ln r_jk: each class's entropy with Guiasu's weights,
 *                   the weight of a grey level its membership (the paper does not state its
 *                   weights: this is the project's choice, docs/algorithms.md);
 *   FWE_UNWEIGHTED  sum_j -sum_k r_jk ln r_jk (the same with weight 1: the choice's effect);
 *   FWE_CHENG       -sum_j P_j ln P_j (Cheng, Chen & Sun: the entropy of the fuzzy partition).
 * Pure: histogram in, parameters out; no I/O. */
#ifndef FWE_H
#define FWE_H

enum fwe_crit { FWE_WEIGHTED, FWE_UNWEIGHTED, FWE_CHENG };

struct fwe_result {
  int a, b, c;      /* membership parameters, bin indices (2 classes: b = (a + c) / 2 rounded down) */
  double t1, t2;    /* thresholds in bins: a bin k is dark for k < t1 (t2: bright for k >= t2; 2 classes: t2 = t1) */
  double score;     /* the criterion at the maximum */
};

/* Maximises criterion crit over every a < b < c (3 classes; 2 classes: every a < c) on the
 * histogram p[0..L-1] (borrowed; any non-negative weights, normalised here), L >= 3 (2 classes: 2).
 * Ties keep the first in the order a, then b, then c (deterministic). A triple where a class has
 * no mass is not a candidate. Returns 0, TP_EINVAL, TP_EEMPTY (no mass, or no candidate) or
 * TP_ENOMEM. */
int fwe_find(const double *p, int L, enum fwe_crit crit, int nclasses, struct fwe_result *r);

#endif
