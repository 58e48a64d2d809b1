/* geom: floating-point measures of tetrahedra and triangles for quality control, reporting and
 * surface distances (not for topological decisions, which use pred.h). Points are double[3], LPS
 * millimetres. */
#ifndef GEOM_H
#define GEOM_H

/* signed volume ((b-a)x(c-a)).(d-a) / 6, positive for a positively oriented tetrahedron */
double geom_tet_volume(const double *a, const double *b, const double *c, const double *d);
/* the six dihedral angles in degrees, at edges ab, ac, ad, bc, bd, cd (0 for a flat tet) */
void geom_tet_dihedrals(const double *a, const double *b, const double *c, const double *d,
                        double deg[6]);
/* smallest of the six dihedral angles, degrees; *max_out (may be NULL) gets the largest */
double geom_tet_min_dihedral(const double *a, const double *b, const double *c, const double *d,
                             double *max_out);
/* circumradius / shortest edge (sqrt(6)/4 = 0.612 for the regular tet; HUGE_VAL when flat) */
double geom_tet_radius_edge(const double *a, const double *b, const double *c, const double *d);
/* circumcentre; returns 0, or -1 (centre untouched) when the tetrahedron is flat */
int geom_tet_circumcentre(const double *a, const double *b, const double *c, const double *d,
                          double centre[3]);
/* circumcentre of triangle abc (in its plane); returns 0, or -1 when degenerate */
int geom_tri_circumcentre(const double *a, const double *b, const double *c, double centre[3]);
/* squared distance from p to triangle abc; q gets the closest point of the triangle */
double geom_tri_closest(const double *p, const double *a, const double *b, const double *c,
                        double q[3]);

#endif
