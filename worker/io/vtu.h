/* vtu: the VTK XML UnstructuredGrid file of a tetrahedral mesh, written and read back.
 *
 * The file is what VTK (vtkXMLUnstructuredGridReader), ParaView and meshio read: version 1.0,
 * little endian, header_type UInt64, compressor vtkZLibDataCompressor, every array in one raw
 * <AppendedData> section, each array compressed in blocks of VTU_BLOCK bytes with VTK's block
 * header [nblocks, block size, last partial block size (0 if full), compressed size of each
 * block] (all UInt64). Contents:
 *   Points                  Float64 x3, patient LPS millimetres (DICOM frame; an XML comment in
 *                           the file says so)
 *   Cells                   connectivity/offsets Int64, types UInt8 (all 10, VTK_TETRA)
 *   CellData  region        Int32 (the mask label; 1 when the mesh has none)
 *   CellData  min_dihedral  Float64 degrees (the smallest of the tetrahedron's six)
 *   PointData boundary      UInt8 (1 on the boundary surface)
 * The reader accepts exactly this layout (plus uncompressed appended data and UInt32 headers, as
 * VTK itself writes them) and validates every size, index and cell type against the file. */
#ifndef VTU_H
#define VTU_H

#include <stddef.h>

#include "tetmesh.h"

#define VTU_BLOCK 65536

/* Writes m to path. min_dihedral (borrowed, may be NULL to write zeros) holds m->nt values;
 * m->region and m->boundary may be NULL (written as 1 and 0). Returns 0, TP_EINVAL, TP_ENOMEM or
 * TP_EIO (err says why). The file is written to path.tmp and renamed, so a reader never sees a
 * partial mesh. */
int vtu_write(const char *path, const struct tetmesh *m, const double *min_dihedral, char *err,
              size_t errlen);

/* Reads a file written by vtu_write (or VTK in the same layout) into *out (caller frees with
 * tetmesh_free; region and boundary are always allocated). When min_dihedral is not NULL it
 * receives a malloc'd array of out->nt values (caller frees), or NULL when the file has none.
 * Returns 0, TP_ENOENT, TP_EIO, TP_ENOMEM or TP_EVTU (err says what is malformed). */
int vtu_read(const char *path, struct tetmesh *out, double **min_dihedral, char *err,
             size_t errlen);

#endif
