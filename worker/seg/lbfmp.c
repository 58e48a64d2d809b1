/* lbfmp: four-phase LBF with two level sets (see lbfmp.h). */
#include "lbfmp.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

int lbfmp_segment(const struct volume *img, const struct mask *domain, const struct mask *init,
                  const struct lbf_params *p, struct mask *out, struct lbf_stats *st, char *err,
                  size_t errlen)
{
  memset(out, 0, sizeof *out);
  for (int a = 0; a < 3; a++)
    if ((domain && domain->dim[a] != img->dim[a]) || init->dim[a] != img->dim[a]) {
      return tp_fail(err, errlen, TP_EINVAL, "lbfmp: domain/init dims differ from the image");
    }
  size_t N = vol_nvox3(img->dim);
  const uint8_t *dom = domain ? domain->data : NULL;
  float *phi1 = NULL, *phi2 = NULL;
  uint8_t *in = NULL;
  int rc = TP_ENOMEM;
  phi1 = lbf__alloc(sizeof(float) * N, 0);
  phi2 = lbf__alloc(sizeof(float) * N, 0);
  in = calloc(N, 1);
  if (!phi1 || !phi2 || !in) goto fail;
  double h[3];
  lbf_grid_steps(img, p, h);
  for (size_t v = 0; v < N; v++) in[v] = init->data[v] >= 2;
  lbf__init_phi(in, img->dim, h, p->band, p->nthreads, phi1);
  for (size_t v = 0; v < N; v++) in[v] = init->data[v] == 3;
  lbf__init_phi(in, img->dim, h, p->band, p->nthreads, phi2);
  free(in);
  in = NULL;
  double lam[4] = {p->lambda1, p->lambda1, p->lambda1, p->lambda1};
  float *ph[2] = {phi1, phi2};
  /* the rule tests the three tissues (phases 0 WM, 2 GM, 3 CSF) inside the domain (outside it
   * there is no tissue); a voxel entering or leaving the fourth phase (1) changes one of theirs */
  rc = lbf__evolve(img, dom, 2, ph, lam, LBF_CONV_PHASE(0) | LBF_CONV_PHASE(2) | LBF_CONV_PHASE(3),
                   p, st, err, errlen);
  if (rc) goto fail;
  rc = mask_alloc(out, img->dim);
  if (rc) goto fail;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  /* global means of the three tissue phases, for the fourth phase's voxels (on img->data, scaled
   * to [0, 255] by the engine with p->img_scratch: the nearest mean is the same) */
  double s[4] = {0}, c[4] = {0};
  for (size_t v = 0; v < N; v++) {
    if (dom && !dom[v]) continue;
    int l = phi1[v] > 0 ? (phi2[v] > 0 ? 3 : 2) : (phi2[v] > 0 ? 0 : 1);
    out->data[v] = (uint8_t)l;
    s[l] += img->data[v];
    c[l] += 1;
  }
  for (size_t v = 0; v < N; v++) {
    if ((dom && !dom[v]) || out->data[v]) continue;
    double x = img->data[v], best = INFINITY;
    int bl = 1;
    for (int l = 1; l <= 3; l++)
      if (c[l] > 0 && fabs(x - s[l] / c[l]) < best) { best = fabs(x - s[l] / c[l]); bl = l; }
    out->data[v] = (uint8_t)bl;
  }
  rc = 0;
fail:
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "lbfmp: out of memory");
  free(in);
  free(phi1);
  free(phi2);
  return rc;
}
