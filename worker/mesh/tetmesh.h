/* tetmesh: a tetrahedral mesh, the plain struct the mesher produces and vtu.c writes.
 * Coordinates are patient LPS millimetres. Every tetrahedron (a,b,c,d) is positively oriented:
 * ((b-a) x (c-a)) . (d-a) > 0, which is also VTK's convention for cell type 10. */
#ifndef TETMESH_H
#define TETMESH_H

#include <stddef.h>
#include <stdint.h>

struct tetmesh {
  double *xyz;       /* owned: tetmesh_free(); 3*nv coordinates */
  int nv;            /* vertices */
  int *tet;          /* owned: 4*nt vertex indices, positively oriented */
  int nt;            /* tetrahedra */
  int *region;       /* owned, may be NULL: nt region labels (the mask label meshed) */
  uint8_t *boundary; /* owned, may be NULL: nv flags, 1 for a vertex on the boundary surface */
};

struct surface;

/* ---- tetmesh.c: freeing, validity checks and quality of a mesh ---- */

/* Frees every owned array and zeroes the struct; NULL or an already-freed mesh is a no-op. */
void tetmesh_free(struct tetmesh *m);

#define TETMESH_DIH_BINS 18 /* dihedral histogram: 10-degree bins over [0, 180] */
#define TETMESH_RE_BINS 9   /* radius-edge histogram, bin upper edges in tetmesh_re_edges[] */
extern const double tetmesh_re_edges[TETMESH_RE_BINS]; /* last is +infinity */

struct tetmesh_report {
  long bad_index;        /* tetrahedra with an index out of range or a repeated vertex */
  long nonpositive;      /* tetrahedra not positively oriented (exact orient3d <= 0) */
  long interior_faces;   /* faces shared by two tetrahedra with opposite orientations */
  long boundary_faces;   /* faces of exactly one tetrahedron */
  long nonconforming;    /* faces in more than two tetrahedra, or twice with the same orientation */
  long boundary_bad_edges; /* boundary edges not in exactly two boundary faces, opposite ways */
  long boundary_flag_bad;  /* vertices whose m->boundary flag disagrees with the boundary faces */
  long unused_vertices;    /* vertices of no tetrahedron (reported, not a failure) */
  double volume;           /* sum of tetrahedron volumes, mm^3 */
  double boundary_volume;  /* volume enclosed by the boundary faces (divergence theorem) */
  double min_dihedral, max_dihedral; /* degrees, over all tetrahedra */
  double max_radius_edge;  /* circumradius / shortest edge, worst tetrahedron */
  long dihedral_hist[TETMESH_DIH_BINS]; /* all six dihedral angles of every tetrahedron */
  long radius_edge_hist[TETMESH_RE_BINS];
};

/* Checks m: indices, positive orientation, conformity (each face in one tetrahedron, or two with
 * opposite orientations), a closed oriented boundary, the boundary flags (when m->boundary) and
 * |volume - boundary_volume| <= 1e-9 * volume; fills *r (always) and the quality figures.
 * Returns 0 when every check passes, TP_EMESH when one fails (err says which), TP_ENOMEM. */
int tetmesh_check(const struct tetmesh *m, struct tetmesh_report *r, char *err, size_t errlen);

/* The boundary faces of m as a surface, outward-facing, with only the vertices they use (in the
 * order of m's vertices). *out is filled (caller frees with surface_free). Returns 0, TP_ENOMEM or
 * TP_EMESH (a face in more than two tetrahedra). */
int tetmesh_boundary(const struct tetmesh *m, struct surface *out);

/* Region labels from a label grid: the tetrahedra connected through shared faces form the
 * mesh's parts (one per closed boundary component, cavities aside); each part gets the label
 * most of its tetrahedra's centroids fall on (nearest voxel of lab, a dim[0] x dim[1] x dim[2]
 * grid reached through lps_to_ijk; label 0 and voxels outside the grid do not vote; a part
 * with no vote gets 0). m->region must be allocated. *nparts (may be NULL) gets the number of
 * parts. Returns 0 or TP_ENOMEM. */
int tetmesh_regions(struct tetmesh *m, const uint8_t *lab, const int dim[3], const double lps_to_ijk[4][4],
                    int *nparts);

/* Fills out[nt] with each tetrahedron's smallest dihedral angle in degrees. */
void tetmesh_min_dihedrals(const struct tetmesh *m, double *out);

#endif
