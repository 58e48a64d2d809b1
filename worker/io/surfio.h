/* surfio: a triangle surface (surface.h, patient LPS millimetres) written in the format its file
 * name ends with, each stating its frame where the format has room for it:
 *   .stl             binary STL: float32 coordinates, one facet normal per triangle (the
 *                    right-hand normal, outward), the 80-byte header text SURFIO_STL_HEADER
 *                    ("SPACE=LPS", the tag 3D Slicer reads from STL headers)
 *   .vtp             VTK XML PolyData 1.0, binary appended, zlib-compressed: Float64 points,
 *                    Int64 polys (connectivity, offsets); FieldData string arrays SPACE = "LPS"
 *                    (the array 3D Slicer reads from VTK XML files) and UNITS = "mm"
 *   .off, .off.gz    OFF through off.c (its last line a comment naming the frame)
 * Any other ending is refused: surfio_format says so before anything is computed. */
#ifndef SURFIO_H
#define SURFIO_H

#include <stddef.h>

#include "surface.h"

enum surfio_format { SURFIO_UNKNOWN = -1, SURFIO_OFF, SURFIO_STL, SURFIO_VTP };

/* The endings surfio_write takes, for messages and usage text. */
#define SURFIO_ENDINGS ".stl, .vtp, .off or .off.gz"
/* The STL header's text (NUL-padded to 80 bytes; it does not start with "solid", so no reader
 * takes the file for ASCII STL). */
#define SURFIO_STL_HEADER "tetrapacs surface SPACE=LPS UNITS=mm (patient LPS millimetres, DICOM frame)"

/* The format path's file name asks for by its ending (any case, after at least one other
 * character: "dir/.stl" has none), or SURFIO_UNKNOWN. */
enum surfio_format surfio_format(const char *path);

/* Writes s (borrowed) to path in the format of its ending. Returns 0, TP_EINVAL (an unknown
 * ending: err names the endings taken; or a triangle index out of range; nothing is written),
 * TP_ENOMEM, TP_ENOTSUP (a big-endian host, VTP) or TP_EIO (err says why; a partly written file
 * is removed). */
int surfio_write(const char *path, const struct surface *s, char *err, size_t errlen);

#endif
