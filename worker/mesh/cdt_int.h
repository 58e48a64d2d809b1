/* cdt_int.h: the mesher's working state, shared by cdt.c (recovery, colouring, extraction) and
 * tetq.c (refinement, sliver elimination). Not a public API. */
#ifndef CDT_INT_H
#define CDT_INT_H

#include <stdint.h>

#include "dt3.h"

struct cdt_sub { int v[3]; int f; }; /* a subface, outward right-hand order; f: the facet it
                                       subdivides (a representative input triangle), -1 once
                                       the subface is dead */
struct cdt_eent { int s0, s1; };          /* edge hash entry: its two subfaces (cdt.c) */

struct cdt {
  struct dt3 d;
  struct cdt_sub *sf;                 /* subfaces, dead ones kept (ids are stable) */
  int nsf, sfcap;
  struct cdt_eent *eh; int ehcap, ehn; /* open addressing, key (a<b); a subface is found
                                         through its edge (cdt__sub_lookup) */
  int eh_dense;                       /* 1 once the input is in: the table may fill to 3/4 */
  int *queue, nq, qcap;               /* subfaces to check: this stack first, then ids */
  int qinit;                          /* qinit-1 .. 0 (the input triangles, not stored) */
  int loading;                        /* 1 while the input triangles go in (not queued) */
  uint8_t *bnd; int bndcap;           /* per vertex: 0 interior, 1 input vertex, 2 on an input
                                         edge (may slide along cdt__con), 3 inside a facet (may
                                         slide in the plane normal to it) */
  int *conv; double *cond;            /* the sliding constraints' vertices (increasing) and */
  int ncon, concap;                   /* unit directions, 3 each (cdt__con) */
  int8_t *col; int colcap;            /* per tet slot: 1 inside, 0 outside, -1 unknown */
  int steiner, steiner_surface, max_steiner, lost_edges, lost_faces;
  int *tmp, tmpcap;                   /* scratch */
  int *fl, nfl, flcap;                /* Lawson flip stack (subfaces) */
  uint8_t *qbit; int qbits, qbitcap;  /* tetq's work list of a pass, one bit per tet slot below
                                         qbits: set for the tets queued at the pass's start,
                                         cleared when a slot's tet is destroyed (cdt__unqueue) */
  uint64_t rng;                       /* xorshift: split positions */
};

/* tet slot t is being destroyed (a cavity, a local replacement): off tetq's work list */
static inline void cdt__unqueue(struct cdt *c, int t)
{
  if (t < c->qbits) c->qbit[t >> 3] &= (uint8_t)~(1u << (t & 7));
}

int cdt__sub_lookup(const struct cdt *c, int a, int b, int e);    /* subface id or -1 */
int cdt__face_is_sub(const struct cdt *c, int t, int i);           /* face i of tet t a subface? */
int cdt__star(struct cdt *c, int v); /* tets holding v into c->tmp (BFS order); count or -1 */
/* insert point p (on the surface when `surface`): pushes the subfaces its cavity destroys on the
 * queue; returns the vertex id or a negative TP_E* */
int cdt__insert(struct cdt *c, const double p[3], int hint, int surface);
/* record the sliding constraint of surface vertex v: kind 2 (line along dir) or 3 (plane normal dir) */
int cdt__set_con(struct cdt *c, int v, int kind, const double dir[3]);
/* the unit direction of vertex v's sliding constraint (bnd 2 or 3), NULL if it has none */
const double *cdt__con(const struct cdt *c, int v);
/* split subface s for recovery or encroachment: circumcentre, or the midpoint of an edge */
int cdt__split_sub(struct cdt *c, int s);
/* process the queue until every live subface is a face of the triangulation */
int cdt__recover(struct cdt *c, char *err, size_t errlen);
/* colour every tet (col[]) by parity from the infinite vertex; TP_ESURFACE if inconsistent */
int cdt__colour(struct cdt *c, char *err, size_t errlen);
int cdt__grow_col(struct cdt *c);

#endif
