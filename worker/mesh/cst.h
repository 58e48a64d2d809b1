/* cst: the constrained mesher's working state (struct cst: the triangulation, its subfaces with
 * their edge hash, the vertices' sliding constraints, the tets' colours) and the queries on it
 * that the stages share. The stages use it in order and never call each other back: cdt.c
 * (recovery, colouring, extraction, and cdt_mesh_surface, which runs them) and tetq.c (refinement,
 * sliver elimination). Not for other callers. */
#ifndef CST_H
#define CST_H

#include <stdint.h>

#include "dt3.h"

struct cst_sub { int v[3]; int f; }; /* a subface, outward right-hand order; f: the facet it
                                       subdivides (a representative input triangle), -1 once
                                       the subface is dead */
struct cst_eent { int s0, s1; };          /* edge hash entry: its two subfaces */

struct cst {
  struct dt3 d;
  struct cst_sub *sf;                 /* subfaces, dead ones kept (ids are stable) */
  int nsf, sfcap;
  struct cst_eent *eh; int ehcap, ehn; /* open addressing, key (a<b); a subface is found
                                         through its edge (cst_sub_lookup) */
  int eh_dense;                       /* 1 once the input is in: the table may fill to 3/4 */
  int *queue, nq, qcap;               /* subfaces to check: this stack first, then ids */
  int qinit;                          /* qinit-1 .. 0 (the input triangles, not stored) */
  int loading;                        /* 1 while the input triangles go in (not queued) */
  uint8_t *bnd; int bndcap;           /* per vertex: 0 interior, 1 input vertex, 2 on an input
                                         edge (may slide along cst_con), 3 inside a facet (may
                                         slide in the plane normal to it) */
  int *conv; double *cond;            /* the sliding constraints' vertices (increasing) and */
  int ncon, concap;                   /* unit directions, 3 each (cst_con) */
  int8_t *col; int colcap;            /* per tet slot: 1 inside, 0 outside, -1 unknown */
  int steiner, steiner_surface, max_steiner, lost_edges, lost_faces;
  int *tmp, tmpcap;                   /* scratch */
  int *fl, nfl, flcap;                /* Lawson flip stack (subfaces) */
  uint8_t *qbit; int qbits, qbitcap;  /* tetq's work list of a pass, one bit per tet slot below
                                         qbits: set for the tets queued at the pass's start,
                                         cleared when a slot's tet is destroyed (cst_unqueue) */
  uint64_t rng;                       /* xorshift: split positions */
};

/* tet slot t is being destroyed (a cavity, a local replacement): off tetq's work list */
static inline void cst_unqueue(struct cst *c, int t)
{
  if (t < c->qbits) c->qbit[t >> 3] &= (uint8_t)~(1u << (t & 7));
}

int cst_sub_lookup(const struct cst *c, int a, int b, int e);    /* subface id or -1 */
int cst_face_is_sub(const struct cst *c, int t, int i);           /* face i of tet t a subface? */
int cst_star(struct cst *c, int v); /* tets holding v into c->tmp (BFS order); count or -1 */
/* record the sliding constraint of surface vertex v: kind 2 (line along dir) or 3 (plane normal dir) */
int cst_set_con(struct cst *c, int v, int kind, const double dir[3]);
/* the unit direction of vertex v's sliding constraint (bnd 2 or 3), NULL if it has none */
const double *cst_con(const struct cst *c, int v);
/* the subface of an edge-hash entry's code (id << 2 | k) */
#define CST_ES(code) ((code) < 0 ? -1 : (code) >> 2)
/* edge (a, b)'s entry; with create, a new empty one if there is none (the caller fills it at
 * once); NULL if none (or out of memory) */
struct cst_eent *cst_eh_get(struct cst *c, int a, int b, int create);
/* the sorted vertex pair of entry e */
void cst_ekey(const struct cst *c, const struct cst_eent *e, int *a, int *b);
/* a new subface (a, b, e) in outward order, facet f; queued for checking (flip stack and queue)
 * unless loading. 0, TP_ENOMEM, TP_ESURFACE (a third triangle on an edge) */
int cst_sub_add(struct cst *c, int a, int b, int e, int f);
void cst_sub_kill(struct cst *c, int id); /* subface id dies: off its edges */
/* a tet holding vertices a, b and (when e >= 0) e, searched in the star of a; -1 if none */
int cst_star_find(struct cst *c, int a, int b, int e);
int cst_grow_bnd(struct cst *c, int nv); /* bnd[] covers nv vertices (new ones 0); TP_ENOMEM */
int cst_grow_col(struct cst *c);         /* col[] covers every tet slot (new ones -1); TP_ENOMEM */
void cst_free(struct cst *c);            /* frees everything and zeroes *c */

#endif
