/* aom: overlap through both geometries (see aom.h). */
#include "aom.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "tp_err.h"

int aom_resample(const struct mask *src, const int dim[3], const double ijk_to_lps[4][4],
                 struct mask *out)
{
  memset(out, 0, sizeof *out);
  double inv[4][4], m[4][4];
  if (vol_mat_invert(inv, src->ijk_to_lps)) return TP_EGEOMETRY;
  vol_mat_mul(m, inv, ijk_to_lps); /* out voxel -> src voxel */
  int rc = mask_alloc(out, dim);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, ijk_to_lps);
  int s0 = src->dim[0], s1 = src->dim[1], s2 = src->dim[2];
  for (int k = 0; k < dim[2]; k++)
    for (int j = 0; j < dim[1]; j++) {
      double b[3];
      for (int r = 0; r < 3; r++) b[r] = m[r][1] * j + m[r][2] * k + m[r][3];
      uint8_t *row = out->data + ((size_t)k * dim[1] + j) * dim[0];
      for (int i = 0; i < dim[0]; i++) {
        long x = lround(b[0] + m[0][0] * i), y = lround(b[1] + m[1][0] * i),
             z = lround(b[2] + m[2][0] * i);
        if (x < 0 || y < 0 || z < 0 || x >= s0 || y >= s1 || z >= s2) continue;
        row[i] = src->data[((size_t)z * s1 + y) * s0 + x];
      }
    }
  return 0;
}

int aom_compute(const struct mask *a, const struct mask *b, const int *labels, int n,
                struct aom_result *res)
{
  struct mask bm;
  int rc = aom_resample(b, a->dim, a->ijk_to_lps, &bm);
  if (rc) return rc;
  size_t N = vol_nvox3(a->dim);
  for (int q = 0; q < n; q++) {
    int l = labels[q];
    size_t na = 0, nb = 0, nab = 0;
    for (size_t v = 0; v < N; v++) {
      int ia = l < 0 ? a->data[v] != 0 : a->data[v] == l;
      int ib = l < 0 ? bm.data[v] != 0 : bm.data[v] == l;
      na += ia;
      nb += ib;
      nab += ia && ib;
    }
    res[q].label = l;
    res[q].na = na;
    res[q].nb = nb;
    res[q].nab = nab;
    res[q].aom = na + nb ? 2.0 * (double)nab / (double)(na + nb) : 1.0;
  }
  mask_free(&bm);
  return 0;
}
