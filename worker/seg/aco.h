/* aco: the source paper's improved ant-colony pixel clustering (its eqs. 3-12), k tissue classes
 * inside a domain. The method's full description, the constants the paper leaves unstated and how
 * it runs on a 256^3 volume in minutes are in aco.c and docs/algorithms.md. Deterministic for a
 * given seed and independent of the thread count. Labels 1..k in increasing centre order.
 *
 * Two stages. The colony (eqs. 3-8): every voxel is an ant with the feature vector (grey value,
 * gradient magnitude, 3x3x3 window mean weighted by the window similarity of eq. 12); ants with the
 * same quantised features are one group on the joint feature histogram; each iteration every ant
 * picks a cluster by the transition probability of eq. 5 (pheromone weighted by W of eq. 9,
 * heuristic r / d of the weighted distance of eq. 3 to the cluster centres), the pheromone decays
 * and is laid again (eqs. 4, 6-8), and the centres follow the ants that chose them (the guiding
 * function). The walk (eqs. 9-11): ants then move on the voxel grid, each with its colony class,
 * choosing the next neighbour by the pheromone weighting W (eq. 9), the direction inertia (eq. 10)
 * and a guide toward windows like their class, and lay the release amount of eq. 11; a voxel's
 * label is then eq. 5's most probable cluster with the walk's pheromone.
 */
#ifndef ACO_H
#define ACO_H

#include <stddef.h>

#include "vol.h"

struct aco_params {
  int k;                 /* clusters, 2..8 */
  unsigned long seed;    /* the random choices' seed (--random-seed); default 1 */
  int nthreads;          /* 0 = tpool_default_threads() */
  double weight[3];      /* p_k of eq. 3: grey, gradient magnitude, neighbourhood mean; default
                            0.4, 0.1, 0.5 (normalised to sum 1) */
  double sim_h;          /* eq. 12's window similarity exp(-(x_y - x_v)^2 / (2 h^2)) weighs the window
                            mean, h = sim_h x the noise's s.d. (estimated); 0 = the plain mean;
                            default 1.5 */
  double beta;           /* exponent of the heuristic eta = r / d in eq. 5; default 8 */
  double alpha;          /* the colony's pheromone weight: W(tau) of eq. 9 with exponent alpha in eq. 5
                            (alpha plays tau^alpha's part); default 0.5 */
  double w_beta;         /* W(sigma) = (1 + sigma / (1 + w_delta sigma))^w_beta (eq. 9); default 3.5 */
  double w_delta;        /* default 0.2 */
  double rho;            /* the colony's pheromone decay (eq. 6); default 0.5 */
  int max_iter;          /* the colony's iterations at most; default 50 */
  double tol;            /* the colony stops when no centre moves more than tol (features are in
                            units of the domain's grey range); default 1e-3 */
  int walk_steps;        /* steps of each ant on the grid; 0 = no walk (the colony's labels);
                            default 5 */
  double walk_rho;       /* the grid pheromone's evaporation per step; default 0.015 */
  double release_eta;    /* eq. 11: release T = release_eta + release_p * the guide G_j; */
  double release_p;      /*   defaults 0.07 and 1.26 */
  double spatial;        /* weight of the walk's pheromone in the final labels (the exponent of
                            W(sigma) there; 0 = the colony's centres by eq. 5's heuristic only);
                            default 0.25 */
};

void aco_params_default(struct aco_params *p);

struct aco_result {
  int k;
  double centre[8];      /* grey-value centres, increasing */
  int iterations;        /* the colony's */
  int converged;         /* 1: the colony stopped by tol, 0: by max_iter */
  size_t groups;         /* ant groups: occupied cells of the joint feature histogram */
  double radius;         /* the cluster radius r of eq. 4 at the end (feature units) */
  double noise_sd;       /* the noise's s.d. estimated (grey units; 0 when sim_h is 0) */
  double window_h;       /* h of eq. 12's window similarity, sim_h x noise_sd (0: the plain mean) */
  int walk_steps;        /* steps each ant walked (0: no walk) */
  size_t ants;           /* ants that walked (one per domain voxel, or a regular subset) */
};

/* Clusters img's voxels inside domain (borrowed; NULL = all; non-zero = in). *out gets img's dims
 * and geometry with labels 1..k inside the domain, 0 outside (caller frees: mask_free); res may be
 * NULL. Returns 0, TP_EINVAL, TP_ENOMEM or TP_EEMPTY; err says why. */
int aco_segment(const struct volume *img, const struct mask *domain, const struct aco_params *p,
                struct mask *out, struct aco_result *res, char *err, size_t errlen);

#endif
