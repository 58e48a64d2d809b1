/* api_series: one series.
 *   GET /api/v1/series/{SeriesInstanceUID}   200 the series: Modality, SeriesDescription,
 *       SeriesNumber, NumberOfSeriesRelatedInstances, state (receiving | stable), geometry, and
 *       per profile its result state (none | queued | running | ready | failed with reason | stale),
 *       and the study's urgency and requested time (wanted_at) as ingest read them (null: none)
 * The geometry comes from the index rows (Rows, Columns, PixelSpacing, ImageOrientationPatient,
 * ImagePositionPatient of every instance): dims [Columns, Rows, slices] in the order of the
 * worker's volume (i along a row), spacing_mm [column, row, slice] likewise, pixel_spacing as
 * DICOM has it ([row, column]), the slice spacing from the positions projected on the slice
 * normal. When the rows cannot give it (instances indexed before schema version 5 have no
 * spacing and orientation; mixed sizes or orientations) it is null and geometry_unknown says why.
 * Errors: 400 invalid_uid, 404 unknown_series, 503. See docs/api.md. */
#ifndef API_SERIES_H
#define API_SERIES_H

#include <stddef.h>

#include "http.h"

int api_series_get(const struct http_req *req, struct http_resp *resp);

/* ---- pure helpers (unit-tested) ---- */

/* One slice as the geometry needs it (parsed from an index row). */
struct api_series_slice {
  long rows, columns;          /* 0 = absent */
  int has_ps, has_iop, has_ipp;
  double ps[2];                /* PixelSpacing: row spacing, column spacing (mm) */
  double iop[6];               /* ImageOrientationPatient: row direction, column direction */
  double ipp[3];               /* ImagePositionPatient (mm, LPS) */
};

struct api_series_geom {
  int known;                   /* 0: reason says why */
  char reason[160];
  long dims[3];                /* Columns, Rows, slices */
  double pixel_spacing[2];     /* row, column (as DICOM) */
  double spacing_mm[3];        /* column, row, slice (as the volume's i, j, k) */
  int has_slice_spacing;       /* 0 with one slice */
  double slice_spacing;        /* mean step along the normal between adjacent slices (mm) */
  int uniform;                 /* every step within 1 % (and 0.01 mm) of the mean */
  double orientation[6];
  double normal[3];            /* row direction x column direction */
};

/* Parses "a\b\c..." into exactly n doubles: 1, or 0 if it has another count or a bad number. */
int api_series_numbers(const char *s, double *out, int n);
/* The geometry of n slices (order irrelevant). Always fills *g (known = 0 with a reason when the
 * slices do not give one). */
void api_series_geometry(const struct api_series_slice *v, size_t n, struct api_series_geom *g);

#endif
