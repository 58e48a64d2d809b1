/* dt3: 3D Delaunay triangulation by Bowyer-Watson point insertion (the paper's step 3), the kernel
 * under the constrained mesher (cdt.c) and the quality stage (tetq.c).
 *
 * Tetrahedra live in one flat array: tet t has vertices TV(t)[0..3], positively oriented, and
 * neighbours TN(t)[i] = (u << 2) | j: tet u's face j is t's face i (the face opposite TV(t)[i]).
 * The convex hull is closed by one infinite vertex DT3_INF: each hull face abc carries an infinite
 * tet (a,b,c,INF), INF always in slot 3, "positive" in the sense that INF stands for a point far
 * beyond the face. Why the infinite vertex and not the paper's super-tetrahedron: with a
 * super-tetrahedron the hull of the input is only approximated (tets joining input points to the
 * super vertices are thrown away, and on coplanar hull points, a voxel grid's faces, the Delaunay
 * tets that should fill the hull can be among them), and the super vertices' huge coordinates cost
 * the floating-point filter its precision. The infinite vertex keeps the exact hull, every tet of
 * the hull stays, and insertion outside the hull is the same cavity operation (TetGen, CGAL, Gmsh).
 *
 * Ownership: struct dt3 owns every array; dt3_free() releases them (dt3_free on a zeroed struct
 * is a no-op). Not thread-safe: one triangulation per thread. */
#ifndef DT3_H
#define DT3_H

#include <stddef.h>
#include <stdint.h>

#define DT3_INF (-1)  /* the infinite vertex */
#define DT3_DEAD (-2) /* TV(t)[0] of a free slot */

struct dt3 {
  double *xyz;    /* 3*vcap vertex coordinates, vertex i at xyz[3i] */
  int nv, vcap;   /* vertices stored */
  int *tt;        /* 8*tcap: per tet slot 4 vertices then 4 neighbour codes (u << 2 | j), one
                     32-byte record so that a tet is one cache access; use TV(t), TN(t) */
  uint32_t *mark; /* tcap per-slot stamps for cavity search; free for callers between calls */
  int nt, tcap;   /* slots used (live and free), capacity */
  int nlive;      /* live tets, finite and infinite */
  int *freel;     /* free slots */
  int nfree, freecap;
  int *v2t;       /* vcap: a hint, a tet that held the vertex (may be stale: dt3_vertex_tet) */
  uint32_t stamp; /* current cavity stamp (even) */
  int last;       /* tet where the next walk starts */
  int *cav, ncav, cavcap; /* the cavity of the last dt3_cavity(): tets */
  int *bnd, nbnd, bndcap; /* its boundary faces (t << 2 | i), the neighbour across is outside */
  /* internal to dt3.c: the cavity's boundary faces as the new tets will hold them (bf, bndcap
   * records), the local vertex numbers and the directed-edge table of dt3_commit's gluing, and
   * the edge hash of its fallback for cavities with more than 31 boundary vertices */
  struct dt3_bface {
    int v[3], out;
  } * bf;
  uint8_t *vloc; /* vcap */
  int *emap;     /* 32 * 32 */
  struct dt3_hent {
    uint32_t a, b, stamp;
    int val;
  } * hash;
  uint32_t hstamp;
  int hcap;
  uint64_t rng; /* xorshift state: walk randomisation and BRIO rounds */
  int ghost;    /* -1, or a slot that stands for everything outside a region (cdt.c, once the
                   tets outside its surface are dropped): faces on the region's boundary have
                   it as their neighbour; it is never part of a cavity (its stamp is "out" in
                   every search), so insertions stay inside the region */
};

/* an empty triangulation with room for about vcap vertices (it grows); 0 or TP_ENOMEM */
int dt3_init(struct dt3 *d, int vcap);
void dt3_free(struct dt3 *d);
/* Delaunay triangulation of n points (an empty d from dt3_init): inserts them in BRIO order along a
 * Hilbert curve; vertex ids are assigned in insertion order. id_out (n ints, may be NULL) gets each
 * input point's vertex id; duplicates get the id of the first copy. TP_EMESH with a message when
 * all points are coplanar (no 3D triangulation exists), TP_ENOMEM. */
int dt3_build(struct dt3 *d, const double *xyz, int n, int *id_out, char *err, size_t errlen);
/* point location by a visibility walk from `hint` (or the last tet): a live tet that contains p
 * (closed), or an infinite tet whose hull face p sees */
int dt3_locate(struct dt3 *d, const double p[3], int hint);
/* insert one more point p; returns its vertex id (>= 0), or the id of an existing vertex at the
 * same coordinates, or a negative TP_E* code. hint as for dt3_locate. */
int dt3_insert(struct dt3 *d, const double p[3], int hint);
/* the two halves of dt3_insert, for callers that look at the cavity before committing (cdt.c):
 * dt3_push_vertex stores p as vertex id nv (returns it or TP_ENOMEM); dt3_cavity computes the
 * conflict region of vertex v from the located tet `start` into cav/bnd (returns 0, or 1 + the id
 * of an existing vertex v coincides with, and then no cavity, or TP_ENOMEM); dt3_commit replaces
 * the cavity by the tets joining v to its boundary (0 or TP_ENOMEM; afterwards bnd[0..nbnd) holds
 * the new tets' slots; each new tet holds v in slot 0, and its face 0 is the old boundary face);
 * dt3_pop_vertex forgets an uncommitted last vertex. */
int dt3_push_vertex(struct dt3 *d, const double p[3]);
int dt3_cavity(struct dt3 *d, int v, int start);
int dt3_commit(struct dt3 *d, int v);
void dt3_pop_vertex(struct dt3 *d);
/* a fresh even stamp for callers' own searches over d->mark (values stamp, stamp+1 are theirs
 * until the next dt3_cavity or dt3_new_stamp) */
uint32_t dt3_new_stamp(struct dt3 *d);
/* conflict test of tet t with vertex v under the perturbed Delaunay criterion (1 in conflict) */
int dt3_conflict(const struct dt3 *d, int t, int v);
/* a live tet incident to vertex v (finite or infinite), refreshing the v2t hint; -1 if v is not
 * in the triangulation */
int dt3_vertex_tet(struct dt3 *d, int v);
/* live finite tetrahedra */
int dt3_count_finite(const struct dt3 *d);
/* Hilbert-curve key of p in the box [lo, lo + 1024*cell) (30 bits), for ordering */
uint32_t dt3_hilbert_key(const double p[3], const double lo[3], double cell);

/* vertices (4) and neighbour codes (4) of tet t, for code that has a `d` in scope */
#define TV(t) (d->tt + 8 * (size_t)(t))
#define TN(t) (d->tt + 8 * (size_t)(t) + 4)

/* The mesher's one random stream (xorshift64, Marsaglia's 13/7/17): walk randomisation and BRIO
 * rounds here, split positions in cdt.c, perturbations in tetq.c; reproducible from the seed. */
static inline uint64_t dt3_rand(uint64_t *s)
{
  uint64_t x = *s;
  x ^= x << 13;
  x ^= x >> 7;
  x ^= x << 17;
  return *s = x;
}
/* uniform in [0, 1), 53 bits */
static inline double dt3_unit(uint64_t *s) { return (double)(dt3_rand(s) >> 11) / 9007199254740992.0; }

static inline int dt3_is_inf(const struct dt3 *d, int t)
{
  return TV(t)[3] == DT3_INF;
}

/* Room for at least need tet records (and their stamps) without moving them again: the one way
 * callers that add tets themselves (tetq.c) grow the arrays, so that the allocation rule (see
 * dt3.c, tet_alloc) lives in one place. 0 or TP_ENOMEM (then nothing changed but tt's block). */
int dt3_reserve(struct dt3 *d, int need);

/* Invariant checks (SQLite's habit: asserts that say where an invariant broke, where
 * tetmesh_check only tells after the fact that the final mesh is wrong). When DT3_CHECKS is
 * true the mesher asserts after every operation that makes tets: dt3_commit (each insertion: the
 * new tets positive, glued both ways), tetq.c's replace (flips, vertex insertion) and pull (a
 * vertex moved: its star still positive); and, once per stage, cdt.c's recovery (every live
 * subface a face of the triangulation) and drop_outside (inside meets outside only at subfaces;
 * every inside tet checked). The checks only read (a star search would move the walk hints and so
 * the mesh): checked runs make the same meshes. An exact orient3d per new tet costs the mesher
 * about 12 % more CPU time (tetra heart_s2 0.31 -> 0.35 s, brain_s2 0.96 -> 1.08 s), too much for
 * every job, so they are on where correctness is being checked: in every run of the test suite
 * (tests/run.sh sets TP_CHECK=1 in the environment, read once at start-up into dt3_checks), in a
 * build with TP_CHECK defined (make SAN=-DTP_CHECK) and in every AddressSanitizer build. */
#if defined(TP_CHECK) || defined(__SANITIZE_ADDRESS__)
#define DT3_CHECKS 1
#else
extern int dt3_checks;  /* $TP_CHECK set and not "0" */
#define DT3_CHECKS dt3_checks
#endif
/* Asserts that slot t holds a live tet, positively oriented (exact orient3d > 0) when finite,
 * whose every neighbour (but the ghost) is live and names t back across the same three vertices.
 * For DT3_CHECKS code only. */
void dt3__check_tet(const struct dt3 *d, int t);

/* Internal, shared with cdt.c and tetq.c: grows the array *p of elem-sized records to hold at
 * least need of them (doubling, then in steps of 2^28 past 2^29, so int capacities cannot
 * overflow); *cap is updated. Returns 0 or TP_ENOMEM (then *p and *cap are unchanged). */
int dt3__grow(void **p, int *cap, int need, size_t elem);

#endif
