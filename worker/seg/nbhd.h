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
  int n = 0;
  for (int dz = -1; dz <= 1; dz++) {
    int zz = z + dz;
    if (zz < 0 || zz >= dim[2]) continue;
    for (int dy = -1; dy <= 1; dy++) {
      int yy = y + dy;
      if (yy < 0 || yy >= dim[1]) continue;
      for (int dx = -1; dx <= 1; dx++) {
        int xx = x + dx;
        if (xx < 0 || xx >= dim[0]) continue;
        size_t j = ((size_t)zz * (size_t)dim[1] + (size_t)yy) * (size_t)dim[0] + (size_t)xx;
        if (!in[j]) continue;
        if (off) off[n] = (dz + 1) * 9 + (dy + 1) * 3 + dx + 1;
        q[n++] = j;
      }
    }
  }
  return n;
}

#endif
