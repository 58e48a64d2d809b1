/* pipe: the worker's pipeline as a library - volume, segment, mesh (and tetra, the mesh's tail
 * from a given surface) each one function over an options struct that fills a report struct.
 * The offline commands (cmd_volume.c, cmd_segment.c, cmd_mesh.c, cmd_tetra.c) only parse their
 * arguments into the options and print the report; `run` (cmd_run.c) calls the same functions,
 * so a job's mask is the offline `segment`'s mask by construction.
 *
 * The stages are named as in the worker's event lines (wevent.h): "volume", "segment",
 * "surface", "remesh", "tetrahedra", "check", "write". An optional progress callback hears each
 * stage start (fraction 0) and end (fraction 1), and in between the long stages' own progress
 * (segment: LBF iterations over max_iter, which may restart when a profile runs the level set
 * more than once; remesh: passes); the report's figures of a stage are filled before its
 * fraction-1 call, so the callback may read them. A mesh whose quality stage failed
 * and fell back to the recovery-only mesh is returned, but never silently: the report's
 * `degraded` is 1 and `reason` says why.
 *
 * These functions read and write files (the pure stages they call do not); they never print or
 * exit. Every pointer in the options is borrowed for the call. */
#ifndef PIPE_H
#define PIPE_H

#include <stddef.h>

#include "cdt.h"
#include "clean.h"
#include "prep.h"
#include "remesh.h"
#include "seg.h"
#include "series.h"
#include "surf.h"
#include "tetmesh.h"
#include "vol.h"

struct cJSON;

struct pipe_progress {
  void (*fn)(void *ctx, const char *stage, double fraction); /* NULL: no callback */
  void *ctx;
};

/* ---- volume: DICOM series -> NIfTI volume ---- */

struct pipe_volume_opts {
  const char *const *inputs;   /* directories or files of one series */
  int ninputs;
  struct series_opts series;   /* series_opts_default */
  struct prep_opts prep;       /* prep_opts_default: none */
  int dicom_window;            /* 1: prep's window from the file's WindowCenter/Width */
  int stream;                  /* 1: planes straight into out_path, the volume never held
                                  whole (only when prep does nothing; *out stays empty) */
  const char *out_path;        /* NIfTI to write (.gz compresses), NULL: none */
  struct pipe_progress progress;
};

struct pipe_volume_report {
  struct series_report series;
  struct prep_log prep;
  struct prep_opts prep_used;  /* the options as run (the file's window for dicom_window) */
  int dim[4];                  /* the volume's, and its geometry */
  double ijk_to_lps[4][4];
  int dtype;                   /* NII_INT16 or NII_FLOAT32 as written; 0 if not written */
  int streamed;                /* 1 if it went the streaming way */
  double seconds;
};

void pipe_volume_opts_default(struct pipe_volume_opts *o);
/* Loads the series, preprocesses it and writes out_path. out (may be NULL) receives the volume
 * unless streamed (caller frees: vol_free). Returns 0 or a TP_E* code; err says why. */
int pipe_volume(const struct pipe_volume_opts *o, struct volume *out, struct pipe_volume_report *r,
                char *err, size_t errlen);

/* ---- segment: DICOM series or NIfTI volume -> label mask ---- */

struct pipe_segment_opts {
  const char *const *inputs;   /* one NIfTI file, or directories / files of one DICOM series */
  int ninputs;
  const char *series_uid;      /* NULL: the DICOM inputs hold one series; set: that one (--series) */
  int threads;                 /* > 0: series decoding and (unless seg.lbf.nthreads is set) the
                                  LBF use this many threads; 0: those modules' defaults */
  struct seg_opts seg;         /* seg_opts_default, then the profile and its parameters */
  const char *out_path;        /* mask NIfTI to write, NULL: none */
  const char *volume_path;     /* the loaded volume as NIfTI too (int16 when its values fit, else
                                  float32; before segmenting), NULL: none */
  struct pipe_progress progress;
};

struct pipe_segment_report {
  int from_nifti;              /* 1: the input was a NIfTI volume (series is then empty) */
  struct series_report series;
  int dim[3];                  /* the mask's (the input's original grid) and its geometry */
  double ijk_to_lps[4][4];
  struct seg_report seg;
  double t_volume, t_segment, t_write; /* seconds */
};

void pipe_segment_opts_default(struct pipe_segment_opts *o);
/* Loads the input, runs the profile, writes out_path. out (may be NULL) receives the mask
 * (caller frees: mask_free). Returns 0 or a TP_E* code (seg_run's, series_load's, nii's). */
int pipe_segment(const struct pipe_segment_opts *o, struct mask *out, struct pipe_segment_report *r,
                 char *err, size_t errlen);

/* ---- tetra: closed surface -> tetrahedral mesh (the tail of mesh) ---- */

struct pipe_tetra_opts {
  struct cdt_opts cdt;         /* cdt_opts_default */
  int orient;                  /* 1: surf_orient_outward first (checks the surface, turns inward
                                  components outward); 0: the caller checked it */
  int check;                   /* 1: tetmesh_check and the mesh's volume against the surface's */
  int region;                  /* > 0: every tetrahedron's region label; 0: cdt's (1) */
  const struct mask *regions;  /* non-NULL: each connected part of the mesh labelled from this
                                  grid (tetmesh_regions), instead of region */
  int quality_bar;             /* 1 (with check): a mesh whose dihedral angles leave
                                  [PIPE_BAR_MIN_DIHEDRAL, PIPE_BAR_MAX_DIHEDRAL] is degraded */
  const char *out_path;        /* VTU to write, NULL: none */
  struct pipe_progress progress;
};

struct pipe_tetra_report {
  int flipped;                 /* components turned outward by orient */
  struct cdt_stats cdt;
  int checked;                 /* 1 if check ran: check and surface_volume are set */
  struct tetmesh_report check;
  double surface_volume;       /* mm^3 */
  int vertices, tets;
  int degraded;                /* 1: the quality stage failed (the mesh is recovery-only), or
                                  with quality_bar the angles leave the bar */
  int below_bar, below_floor;  /* the angles leave the bar; the smallest is below the floor */
  char bar_reason[200];        /* the bar's part of reason, when below_bar */
  char reason[400];            /* why, when degraded */
  double t_orient, t_tetra, t_check, t_write;
};

void pipe_tetra_opts_default(struct pipe_tetra_opts *o);
/* Meshes the region s encloses (s may be reoriented by orient). out (may be NULL) receives the
 * mesh (caller frees: tetmesh_free). Returns 0 or a TP_E* code (cdt's, surf's, TP_EMESH for a
 * failed check, vtu's). A degraded mesh is a success with r->degraded set. */
int pipe_tetra(struct surface *s, const struct pipe_tetra_opts *o, struct tetmesh *out,
               struct pipe_tetra_report *r, char *err, size_t errlen);

/* The quality bar of a mesh of a mask: every dihedral angle within [18, 160] degrees (18 is the
 * bound TetGen's -q states), 15 the floor below which the reason says the mesh is far off it. A
 * mesh outside the bar is still a valid mesh (meshinfo's checks), but never silently: it is
 * "degraded" in mesh's JSON, exit status, meshinfo and the job's result. */
#define PIPE_BAR_MIN_DIHEDRAL 18.0
#define PIPE_BAR_MAX_DIHEDRAL 160.0
#define PIPE_FLOOR_MIN_DIHEDRAL 15.0

/* Whether the range [min_dih, max_dih] (degrees) leaves the bar; if so, reason (may be NULL)
 * gets a sentence saying by how much, and *below_floor (may be NULL) whether min_dih < 15. */
int pipe_quality_bar(double min_dih, double max_dih, char *reason, size_t len, int *below_floor);

/* ---- mesh: label mask -> surface -> remeshed surface -> tetrahedral mesh ---- */

struct pipe_mesh_opts {
  int label;                   /* the voxels equal to label; 0: every non-zero voxel */
  double edge_mm;              /* remeshing target; < 0: 2 x the smallest voxel spacing, and when
                                  that mesh leaves the quality bar, the shorter edges of
                                  PIPE_EDGE_RETRY in turn (when cdt.quality and cdt.min_dihedral
                                  are on); 0: the marching-tetrahedra surface as it is */
  struct clean_opts clean;     /* the mask's cleaning (clean.h), default the generic profile's;
                                  enabled: the regions are the kept components, 1 the largest */
  struct cdt_opts cdt;         /* cdt_opts_default */
  const char *surface_out;     /* the surface that was meshed, in the format of its ending (surfio.h:
                                  .stl, .vtp, .off[.gz]), NULL: none */
  const char *out_path;        /* VTU to write, NULL: none */
  struct pipe_progress progress;
  int reshape;                 /* 1: the first surface remeshed with the fold bound
                                  PIPE_RESHAPE_FOLD and the reshaping cleanup (remesh_opts.reshape;
                                  the ct-organ profile: a smooth organ whose sharp folds are the
                                  rims where the field of view cuts it); 0: as the retries */
};

/* twice the mesher's 18-degree goal: a wedge sharper than that shared by two tets leaves one of
 * them below it */
#define PIPE_RESHAPE_FOLD 36

struct pipe_mesh_report {
  int label;
  double voxel_mm[3];
  double edge_mm;              /* used (0: not remeshed) */
  int edge_tries;              /* surfaces meshed (1 + the retries with shorter edges) */
  struct clean_report clean;   /* the cleaning (clean.ran 0 when it was off) */
  int regions;                 /* distinct region ids in the mesh */
  int mc_triangles;            /* marching tetrahedra's surface */
  struct surf_report surface;  /* the surface that was meshed */
  struct remesh_stats remesh;
  struct pipe_tetra_report tetra; /* degraded and its reason are here */
  double t_surface, t_remesh;
};

/* The default edge's retries, in multiples of the smallest voxel spacing, tried in turn while the
 * mesh leaves the bar (the remesher and the quality stage are sensitive to where the surface's
 * vertices fall: at coarse spacings, 2.5-4.5 mm, a surface of 2 voxels' edges spans plates of
 * bone one or two voxels thick, and one of the shorter edges meshes within the bar where 2 does
 * not). The mesh kept is the first within the bar, else the one whose worst angle,
 * min(min, 0.75 (180 - max)), is the best. */
#define PIPE_EDGE_RETRY {1.25, 1.5, 1.2}

void pipe_mesh_opts_default(struct pipe_mesh_opts *o); /* cleaning: clean_opts_profile(SEG_GENERIC) */
/* Profile p's part of the options, what `mesh --profile P` and a job of profile P both use: the
 * cleaning thresholds (clean_opts_profile) and, for ct-organ, the reshaped first surface. */
void pipe_mesh_opts_profile(enum seg_profile p, struct pipe_mesh_opts *o);
/* Cleans the voxels of m (borrowed) unless o->clean.enabled is 0, and meshes them through
 * pipe_tetra (orient 0, check 1, the quality bar; regions the cleaned components, or without
 * cleaning label or 1). With the default edge (edge_mm < 0), a mesh outside the bar is made
 * again from the surfaces remeshed to PIPE_EDGE_RETRY's edges (the report, the VTU and
 * surface_out are of the mesh kept).
 * Returns 0 or a TP_E* code (mc's, surf's, remesh's, pipe_tetra's). */
int pipe_mesh(const struct mask *m, const struct pipe_mesh_opts *o, struct tetmesh *out,
              struct pipe_mesh_report *r, char *err, size_t errlen);

/* Writes m as VTU with each tetrahedron's smallest dihedral angle (the one mesh writer of the
 * pipeline). Returns 0, TP_ENOMEM or vtu_write's error. */
int pipe_write_vtu(const char *path, const struct tetmesh *m, char *err, size_t errlen);

/* ---- reports as JSON (added to o, a cJSON object; the commands and run.json share them) ---- */

/* The description a segmented mask's NIfTI header holds, "tetrapacs profile=P method=M" (what
 * fslhd and Slicer show), and back: the profile it names (0, or TP_EPROFILE when it names none,
 * as in a mask from another tool), which `mesh` takes when not given --profile. */
void pipe_mask_descrip(const struct seg_report *r, char out[80]);
int pipe_mask_profile(const char *descrip, enum seg_profile *p);
/* seg_report's figures: profile, method, crop, LBF, organ, label_voxels, warning. */
int pipe_seg_json(struct cJSON *o, const struct seg_report *r);
/* The mesh figures under the names `mesh` has always printed, and degraded / degraded_reason /
 * quality_bar. */
int pipe_mesh_json(struct cJSON *o, const struct pipe_mesh_report *r);
/* The tetra figures (cdt statistics, histograms, timings), degraded / degraded_reason. */
int pipe_tetra_json(struct cJSON *o, const struct pipe_tetra_report *r);
/* The quality histograms of a checked mesh (dihedral angles, radius-edge ratios). */
int pipe_quality_json(struct cJSON *o, const struct tetmesh_report *r);

#endif
