/* off: OFF surface files (the triangle surface of surface.h) read and written, plain or gzip. */
#ifndef OFF_H
#define OFF_H

#include <stddef.h>

#include "surface.h"

/* Reads an OFF file (.off, or .off.gz / any gzip file, through zlib): "OFF", counts, vertices,
 * then faces; triangles only (a polygon with more corners is split as a fan). Comments (#) and
 * blank lines are skipped. *out is filled (caller frees with surface_free). Returns 0, TP_ENOENT,
 * TP_EIO, TP_ENOMEM or TP_EOFF (err says where). */
int off_read(const char *path, struct surface *out, char *err, size_t errlen);
/* The last line off_write writes: the frame of every surface (surface.h). */
#define OFF_FRAME_COMMENT "# tetrapacs surface: patient LPS millimetres (DICOM frame: x left, y posterior, z superior)"
/* Writes s as OFF, gzip-compressed when path ends in ".gz" (any case), with %.17g coordinates
 * (exact round trip), OFF_FRAME_COMMENT as its last line. Returns 0 or TP_EIO. */
int off_write(const char *path, const struct surface *s, char *err, size_t errlen);

#endif
