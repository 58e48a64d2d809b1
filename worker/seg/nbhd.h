/* nbhd: the 3x3x3 window of a voxel clipped to the grid and to a domain, the neighbourhood of
 * the clustering methods' local terms (flicm's fuzzy factor of eq. 17; aco's window mean of eq. 12
 * and its walk's guide). One definition, so that they agree on what the window holds and in which
 * order its voxels are summed. Plain data, no allocation. */
#ifndef NBHD_H
#define NBHD_H

#include <stddef.h>
#include <stdint.h>

/* The voxels of the 3x3x3 window about (x, y, z), the centre included, that lie inside the
 * dim[0] x dim[1] x dim[2] grid (x fastest) and in the domain (in[q] != 0), in the order dz, then
 * dy, then dx, each from -1 to 1 (a sum over them is taken in one order, whatever the caller):
 * q[n] their indices and, when off is not NULL, off[n] their offsets' numbers
 * (dz + 1) * 9 + (dy + 1) * 3 + (dx + 1), 13 being the centre. Returns n, 0..27. */
static inline int nbhd_window27(const int dim[3], const uint8_t *in, int x, int y, int z, size_t q[27],
                                int off[27])
{
  /* the window clipped to the grid once, per axis, rather than at each of its 27 offsets */
  int x0 = x > 0 ? -1 : 0, x1 = x + 1 < dim[0] ? 1 : 0;
  int y0 = y > 0 ? -1 : 0, y1 = y + 1 < dim[1] ? 1 : 0;
  int z0 = z > 0 ? -1 : 0, z1 = z + 1 < dim[2] ? 1 : 0;
  size_t n0 = (size_t)dim[0], n01 = n0 * (size_t)dim[1];
  int n = 0;
  for (int dz = z0; dz <= z1; dz++)
    for (int dy = y0; dy <= y1; dy++) {
      size_t row = (size_t)(z + dz) * n01 + (size_t)(y + dy) * n0 + (size_t)x;
      int o = (dz + 1) * 9 + (dy + 1) * 3 + 1;
      for (int dx = x0; dx <= x1; dx++) {
        size_t j = row + (size_t)(ptrdiff_t)dx;
        if (!in[j]) continue;
        if (off) off[n] = o + dx;
        q[n++] = j;
      }
    }
  return n;
}

#endif
