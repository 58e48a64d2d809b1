/* seg: the segmentation profiles (see seg.h). Each profile crops to its region of interest,
 * runs its stages on the crop and pastes the labels back into a mask on the original grid, so
 * the output always has the input's dims and geometry. */
#include "seg.h"

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "aco.h"
#include "clock.h"
#include "clus.h"
#include "flicm.h"
#include "gauss.h"
#include "gcut.h"
#include "lbfmp.h"
#include "mrf.h"
#include "organ.h"
#include "rgrow.h"
#include "thr.h"
#include "tp_err.h"
#include "tpool.h"
#include "wshed.h"

static const char *const profile_names[] = {"mr-brain", "ct-bone", "ct-organ", "generic"};
static const char *const method_names[] = {"default", "lbf", "lbf-const", "kmeans", "fcm",
                                           "kfcm", "region", "otsu", "kapur", "flicm",
                                           "watershed", "aco", "fwe", "graphcut", "mrf", "cheng"};
#define NMETHODS ((int)(sizeof method_names / sizeof method_names[0]))

const char *seg_profile_name(enum seg_profile p)
{
  return (unsigned)p < 4 ? profile_names[p] : "?";
}
const char *seg_method_name(enum seg_method m)
{
  return (unsigned)m < (unsigned)NMETHODS ? method_names[m] : "?";
}
int seg_parse_profile(const char *s, enum seg_profile *out)
{
  for (int i = 0; i < 4; i++)
    if (!strcmp(s, profile_names[i])) { *out = (enum seg_profile)i; return 0; }
  return TP_EPROFILE;
}
int seg_method_is_threshold(enum seg_method m)
{
  return m == SEG_M_OTSU || m == SEG_M_KAPUR || m == SEG_M_FWE || m == SEG_M_CHENG;
}
int seg_method_is_cluster(enum seg_method m)
{
  return m == SEG_M_KMEANS || m == SEG_M_FCM || m == SEG_M_KFCM || m == SEG_M_FLICM || m == SEG_M_ACO ||
         m == SEG_M_MRF;
}
int seg_method_is_seeded(enum seg_method m)
{
  return m == SEG_M_REGION || m == SEG_M_WATERSHED || m == SEG_M_GRAPHCUT;
}
static enum thr_method thr_of(enum seg_method m)
{
  return m == SEG_M_OTSU ? THR_OTSU : m == SEG_M_KAPUR ? THR_KAPUR : m == SEG_M_CHENG ? THR_CHENG : THR_FWE;
}

int seg_parse_method(const char *s, enum seg_method *out)
{
  for (int i = 1; i < NMETHODS; i++)
    if (!strcmp(s, method_names[i])) { *out = (enum seg_method)i; return 0; }
  return TP_EPROFILE;
}

void seg_opts_default(struct seg_opts *o)
{
  memset(o, 0, sizeof *o);
  o->profile = SEG_GENERIC;
  o->method = SEG_M_DEFAULT;
  lbf_params_default(&o->lbf);
  o->lbf.fit_shrink = -1; /* the profile's choice */
  o->random_seed = 1;
  o->bone_hu = 200;
  o->band_mm = 3;
  o->min_component_mm3 = 100;
  struct rgrow_params rp;
  rgrow_params_default(&rp);
  o->rg_k = rp.k;
  o->rg_tol = rp.min_tol;
  o->rg_radius_mm = rp.mean_radius_mm;
  o->open_layers = 2;
}

/* ---- masks: components, holes, boxes ---- */

/* Labels the 6-connected components of the voxels where (m[v] != 0) == fg; comp[v] = component
 * number + 1 (0 for the other voxels); sizes[c] and *ncomp returned (sizes malloc'ed). */
static int components(const uint8_t *m, const int dim[3], int fg, uint32_t *comp, size_t **sizes,
                      size_t *ncomp)
{
  size_t N = vol_nvox3(dim), cap = 64, nc = 0;
  uint32_t *q = malloc(sizeof(uint32_t) * N);
  size_t *sz = malloc(sizeof(size_t) * cap);
  if (!q || !sz) { free(q); free(sz); return TP_ENOMEM; }
  memset(comp, 0, sizeof(uint32_t) * N);
  for (size_t s = 0; s < N; s++) {
    if ((m[s] != 0) != fg || comp[s]) continue;
    if (nc == cap) {
      size_t *t = realloc(sz, sizeof(size_t) * cap * 2);
      if (!t) { free(q); free(sz); return TP_ENOMEM; }
      sz = t;
      cap *= 2;
    }
    size_t head = 0, tail = 0;
    q[tail++] = (uint32_t)s;
    comp[s] = (uint32_t)(nc + 1);
    while (head < tail) {
      size_t v = q[head++];
      size_t nb[6];
      int nn = vol_neighbours6(v, dim, nb);
      for (int k = 0; k < nn; k++)
        if ((m[nb[k]] != 0) == fg && !comp[nb[k]]) {
          comp[nb[k]] = (uint32_t)(nc + 1);
          q[tail++] = (uint32_t)nb[k];
        }
    }
    sz[nc++] = tail;
  }
  free(q);
  *sizes = sz;
  *ncomp = nc;
  return 0;
}

int seg_remove_small(struct mask *m, size_t min_voxels)
{
  size_t N = vol_nvox3(m->dim), *sz, nc;
  uint32_t *comp = malloc(sizeof(uint32_t) * N);
  if (!comp) return TP_ENOMEM;
  int rc = components(m->data, m->dim, 1, comp, &sz, &nc);
  if (rc) { free(comp); return rc; }
  int removed = 0;
  for (size_t c = 0; c < nc; c++) removed += sz[c] < min_voxels;
  for (size_t v = 0; v < N; v++)
    if (comp[v] && sz[comp[v] - 1] < min_voxels) m->data[v] = 0;
  free(sz);
  free(comp);
  return removed;
}

int seg_keep_component(struct mask *m, size_t v0)
{
  size_t N = vol_nvox3(m->dim), *sz, nc;
  uint32_t *comp = malloc(sizeof(uint32_t) * N);
  if (!comp) return TP_ENOMEM;
  int rc = components(m->data, m->dim, 1, comp, &sz, &nc);
  if (rc) { free(comp); return rc; }
  if (!nc) { free(comp); free(sz); return TP_EEMPTY; }
  uint32_t keep = v0 < N ? comp[v0] : 0;
  if (!keep) {
    size_t best = 0;
    for (size_t c = 0; c < nc; c++)
      if (sz[c] > best) { best = sz[c]; keep = (uint32_t)(c + 1); }
  }
  for (size_t v = 0; v < N; v++)
    if (comp[v] != keep) m->data[v] = 0;
  free(sz);
  free(comp);
  return 0;
}

int seg_fill_holes(struct mask *m)
{
  size_t N = vol_nvox3(m->dim), *sz, nc;
  int n0 = m->dim[0], n1 = m->dim[1], n2 = m->dim[2];
  uint32_t *comp = malloc(sizeof(uint32_t) * N);
  if (!comp) return TP_ENOMEM;
  int rc = components(m->data, m->dim, 0, comp, &sz, &nc);
  if (rc) { free(comp); return rc; }
  uint8_t *border = calloc(nc + 1, 1);
  if (!border) { free(comp); free(sz); return TP_ENOMEM; }
  for (int z = 0; z < n2; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++)
        /* an axis of one voxel has no border across it: a single slice's holes are those not
         * connected to its edge (with z in the test, every voxel of a slice was "border") */
        if (x == 0 || y == 0 || x == n0 - 1 || y == n1 - 1 || (n2 > 1 && (z == 0 || z == n2 - 1)))
          border[comp[((size_t)z * n1 + y) * n0 + x]] = 1;
  uint8_t fill = 1;
  for (size_t v = 0; v < N && fill == 1; v++)
    if (m->data[v]) fill = m->data[v];
  for (size_t v = 0; v < N; v++)
    if (comp[v] && !border[comp[v]]) m->data[v] = fill;
  free(border);
  free(sz);
  free(comp);
  return 0;
}

/* fills, slice by slice (k), the zero regions of each slice not connected to its border: the
 * marrow inside a bone's cortical ring */
static int fill_holes_2d(struct mask *m)
{
  int d[3] = {m->dim[0], m->dim[1], 1};
  struct mask sl = {0};
  int rc = mask_alloc(&sl, d);
  if (rc) return rc;
  size_t plane = (size_t)d[0] * d[1];
  for (int k = 0; k < m->dim[2] && !rc; k++) {
    memcpy(sl.data, m->data + plane * k, plane);
    rc = seg_fill_holes(&sl);
    memcpy(m->data + plane * k, sl.data, plane);
  }
  mask_free(&sl);
  return rc;
}

/* ---- plausibility of one organ (ct-organ) ----
 * A seed in fat or in the abdominal wall grows a region that is no organ, and the growth
 * stages cannot tell: measured on the shared CT, seeds in subcutaneous and visceral fat gave
 * masks of 16 % to 80 % of the body at a mean of -63 HU. Three checks of anatomy, none tuned to
 * one organ (the reference liver and spleen of the shared CT: mean 89 and 80 HU, 22 % and 8 % of
 * the body voxels, 23 mm from the skin at least):
 *   mean value >= ORGAN_MIN_HU: soft tissue, not fat (-150..-50 HU) or air;
 *   at most ORGAN_MAX_BODY of the body's voxels: no abdominal organ fills half the body;
 *   no voxel within ORGAN_SKIN_MM (in-plane) of the outside of the body: organs lie inside the
 *   abdominal wall; a region that reaches the skin has leaked into the subcutaneous fat.
 * The body: voxels above -500 HU, the largest connected part, holes filled slice by slice (the
 * lungs and bowel gas are inside it). */
#define ORGAN_MIN_HU -30.0
#define ORGAN_MAX_BODY 0.5
#define ORGAN_SKIN_MM 3.0

static int organ_plausible(const struct volume *img, const struct mask *m, struct seg_report *rep, char *err,
                           size_t errlen)
{
  size_t N = vol_nvox3(img->dim), n = 0, nb = 0;
  double sum = 0;
  struct mask body = {0};
  uint8_t *near = NULL;
  int rc = mask_alloc(&body, img->dim);
  if (rc) return rc;
  for (size_t v = 0; v < N; v++) body.data[v] = img->data[v] > -500;
  if ((rc = seg_keep_component(&body, N)) || (rc = fill_holes_2d(&body))) goto fail;
  /* "near the outside": the outside dilated in-plane by a box of ORGAN_SKIN_MM, row then column */
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  int rx = (int)ceil(ORGAN_SKIN_MM / sp[0]), ry = (int)ceil(ORGAN_SKIN_MM / sp[1]);
  int n0 = img->dim[0], n1 = img->dim[1], n2 = img->dim[2];
  near = malloc(N);
  uint8_t *tmp = malloc(N);
  if (!near || !tmp) { free(tmp); rc = TP_ENOMEM; goto fail; }
  for (int k = 0; k < n2; k++)
    for (int j = 0; j < n1; j++) {
      const uint8_t *b = body.data + ((size_t)k * n1 + j) * n0;
      uint8_t *t = tmp + ((size_t)k * n1 + j) * n0;
      for (int i = 0; i < n0; i++) {
        uint8_t o = 0;
        for (int d = i - rx < 0 ? 0 : i - rx; d <= i + rx && d < n0 && !o; d++) o = !b[d];
        t[i] = o || i - rx < 0 || i + rx >= n0; /* the grid's edge counts as outside */
      }
    }
  for (int k = 0; k < n2; k++)
    for (int i = 0; i < n0; i++)
      for (int j = 0; j < n1; j++) {
        uint8_t o = j - ry < 0 || j + ry >= n1;
        for (int d = j - ry < 0 ? 0 : j - ry; d <= j + ry && d < n1 && !o; d++) o = tmp[((size_t)k * n1 + d) * n0 + i];
        near[((size_t)k * n1 + j) * n0 + i] = o;
      }
  free(tmp);
  size_t touching = 0;
  for (size_t v = 0; v < N; v++) {
    nb += body.data[v];
    if (!m->data[v]) continue;
    n++;
    sum += img->data[v];
    touching += near[v];
  }
  double mean = n ? sum / (double)n : 0, frac = nb ? (double)n / (double)nb : 1;
  rep->organ_mean = mean;
  rep->organ_body_fraction = frac;
  rep->organ_skin_voxels = (long long)touching;
  if (mean < ORGAN_MIN_HU)
    rc = tp_fail(err, errlen, TP_ESEG, "implausible organ: its mean is %.0f HU, below %.0f HU (fat or air, not an organ): "
                 "is the seed inside the organ?", mean, ORGAN_MIN_HU);
  else if (frac > ORGAN_MAX_BODY)
    rc = tp_fail(err, errlen, TP_ESEG, "implausible organ: %.0f %% of the body's voxels (at most %.0f %%): the region "
                 "leaked beyond the organ; is the seed inside the organ?", 100 * frac, 100 * ORGAN_MAX_BODY);
  else if (touching)
    rc = tp_fail(err, errlen, TP_ESEG, "implausible organ: %zu of its voxels lie within %.0f mm of the body's outline "
                 "(an organ lies inside the abdominal wall): is the seed inside the organ?", touching, ORGAN_SKIN_MM);
fail:
  free(near);
  mask_free(&body);
  return rc;
}

static void shift_geometry(const double in[4][4], const int lo[3], double out[4][4])
{
  vol_mat_copy(out, in);
  for (int r = 0; r < 3; r++) out[r][3] = in[r][3] + in[r][0] * lo[0] + in[r][1] * lo[1] + in[r][2] * lo[2];
}

/* crops img to [lo, hi) and maps its values through clamp(lo_v, hi_v) when lo_v < hi_v */
static int crop_volume(const struct volume *img, const int lo[3], const int hi[3], double clo,
                       double chi, struct volume *out)
{
  int d[4] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2], 1};
  int rc = vol_alloc(out, d);
  if (rc) return rc;
  shift_geometry(img->ijk_to_lps, lo, out->ijk_to_lps);
  for (int z = 0; z < d[2]; z++)
    for (int y = 0; y < d[1]; y++) {
      const float *s = img->data + ((size_t)(z + lo[2]) * img->dim[1] + y + lo[1]) * img->dim[0] + lo[0];
      float *t = out->data + ((size_t)z * d[1] + y) * d[0];
      for (int x = 0; x < d[0]; x++) {
        float v = s[x];
        if (clo < chi) v = v < clo ? (float)clo : v > chi ? (float)chi : v;
        t[x] = v;
      }
    }
  return 0;
}

static int crop_mask(const struct mask *m, const int lo[3], const int hi[3], struct mask *out)
{
  int d[3] = {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
  int rc = mask_alloc(out, d);
  if (rc) return rc;
  shift_geometry(m->ijk_to_lps, lo, out->ijk_to_lps);
  for (int z = 0; z < d[2]; z++)
    for (int y = 0; y < d[1]; y++)
      memcpy(out->data + ((size_t)z * d[1] + y) * d[0],
             m->data + ((size_t)(z + lo[2]) * m->dim[1] + y + lo[1]) * m->dim[0] + lo[0], (size_t)d[0]);
  return 0;
}

static void paste_mask(struct mask *full, const struct mask *c, const int lo[3])
{
  for (int z = 0; z < c->dim[2]; z++)
    for (int y = 0; y < c->dim[1]; y++)
      memcpy(full->data + ((size_t)(z + lo[2]) * full->dim[1] + y + lo[1]) * full->dim[0] + lo[0],
             c->data + ((size_t)z * c->dim[1] + y) * c->dim[0], (size_t)c->dim[0]);
}

/* voxels within `layers` city-block steps of the boundary of m, on either side; the passes split
 * over threads by z slabs, each reading one buffer and writing the other (pass 0 marks the
 * boundary, pass l the unmarked voxels next to pass l - 1's marks) */
struct bband {
  const struct mask *m;
  const uint8_t *cur;
  uint8_t *nxt;
  int l;
};

static void bband_pass(void *arg, int t, int nt)
{
  struct bband *B = arg;
  const struct mask *m = B->m;
  int n0 = m->dim[0], n1 = m->dim[1], n2 = m->dim[2];
  int zlo = (int)((long long)n2 * t / nt), zhi = (int)((long long)n2 * (t + 1) / nt);
  size_t pl = (size_t)n0 * n1;
  const uint8_t *d = m->data, *c = B->cur;
  for (int z = zlo; z < zhi; z++)
    for (int y = 0; y < n1; y++)
      for (int x = 0; x < n0; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        if (B->l == 0) {
          int in = d[v] != 0;
          B->nxt[v] = (x > 0 && (d[v - 1] != 0) != in) || (x < n0 - 1 && (d[v + 1] != 0) != in) ||
                      (y > 0 && (d[v - n0] != 0) != in) || (y < n1 - 1 && (d[v + n0] != 0) != in) ||
                      (z > 0 && (d[v - pl] != 0) != in) || (z < n2 - 1 && (d[v + pl] != 0) != in);
          continue;
        }
        uint8_t o = c[v];
        if (!o) {
          uint8_t u = (uint8_t)B->l; /* the previous pass's mark */
          if ((x > 0 && c[v - 1] == u) || (x < n0 - 1 && c[v + 1] == u) ||
              (y > 0 && c[v - n0] == u) || (y < n1 - 1 && c[v + n0] == u) ||
              (z > 0 && c[v - pl] == u) || (z < n2 - 1 && c[v + pl] == u))
            o = (uint8_t)(B->l + 1);
        }
        B->nxt[v] = o;
      }
}

static int boundary_band(const struct mask *m, int layers, int nthreads, struct mask *out)
{
  int rc = mask_alloc(out, m->dim);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, m->ijk_to_lps);
  size_t N = vol_nvox3(m->dim);
  uint8_t *tmp = malloc(N);
  if (!tmp) { mask_free(out); return TP_ENOMEM; }
  int nt = nthreads > 0 ? nthreads : tpool_default_threads();
  if (nt > m->dim[2]) nt = m->dim[2];
  if (nt < 1) nt = 1;
  /* pass l writes into the buffer pass l - 1 read; after the last one, the marks are in out */
  struct bband B = {m, tmp, (layers % 2) ? tmp : out->data, 0};
  B.nxt = (layers % 2) ? tmp : out->data;
  for (int l = 0; l <= layers; l++) {
    B.l = l;
    tpool_run(nt, bband_pass, &B);
    B.cur = B.nxt;
    B.nxt = B.nxt == tmp ? out->data : tmp;
  }
  if (B.cur != out->data) memcpy(out->data, B.cur, N);
  free(tmp);
  for (size_t v = 0; v < N; v++) out->data[v] = out->data[v] != 0;
  return 0;
}

/* ---- mr-brain ---- */

static int brain_domain(const struct volume *img, int nthreads, struct mask *dom, struct seg_report *rep)
{
  size_t N = vol_nvox3(img->dim), zeros = 0;
  int rc = mask_alloc(dom, img->dim);
  if (rc) return rc;
  vol_mat_copy(dom->ijk_to_lps, img->ijk_to_lps);
  for (size_t v = 0; v < N; v++) zeros += img->data[v] == 0;
  if (zeros > N / 10) {
    for (size_t v = 0; v < N; v++) dom->data[v] = img->data[v] > 0;
  } else {
    /* noisy background: smooth (sigma 1 voxel), the background's mean is the histogram mode of
     * the lower half of the range, the floor twice that */
    float *s = malloc(sizeof(float) * N);
    if (!s) return TP_ENOMEM;
    memcpy(s, img->data, sizeof(float) * N);
    struct gauss_kernel k[3];
    for (int a = 0; a < 3; a++) gauss_kernel_make(1.0, 3.0, &k[a]);
    float *f[1] = {s};
    if (gauss_smooth(f, 1, img->dim, k, nthreads)) { free(s); return TP_ENOMEM; }
    double mn = DBL_MAX, mx = -DBL_MAX;
    for (size_t v = 0; v < N; v++) {
      if (s[v] < mn) mn = s[v];
      if (s[v] > mx) mx = s[v];
    }
    enum { B = 1024 };
    static size_t h[B];
    memset(h, 0, sizeof h);
    double bw = (mx - mn) / B + 1e-12;
    for (size_t v = 0; v < N; v++) {
      int b = (int)((s[v] - mn) / bw);
      h[b >= B ? B - 1 : b]++;
    }
    int mode = 0;
    for (int b = 0; b < B / 2; b++)
      if (h[b] > h[mode]) mode = b;
    double floor_v = 2.0 * (mn + (mode + 0.5) * bw);
    for (size_t v = 0; v < N; v++) dom->data[v] = s[v] > floor_v;
    free(s);
    rc = seg_keep_component(dom, (size_t)-1);
    if (rc) return rc;
    rc = seg_fill_holes(dom);
    if (rc) return rc;
    /* the rim between the noise floor and the CSF (background partly in the voxel) leaves the
     * domain: voxels below the midpoint of the background's mean and the darkest of three
     * K-means centres */
    struct clus_params cp;
    clus_params_default(&cp);
    struct mask cl;
    struct clus_result cr;
    rc = clus_segment(img, dom, &cp, &cl, &cr, NULL, 0);
    if (rc) return rc;
    mask_free(&cl);
    double bg = 0.5 * floor_v, cut = 0.5 * (bg + cr.centre[0]);
    for (size_t v = 0; v < N; v++)
      if (img->data[v] < cut) dom->data[v] = 0;
    rc = seg_keep_component(dom, (size_t)-1);
    if (rc) return rc;
  }
  size_t n = 0;
  for (size_t v = 0; v < N; v++) n += dom->data[v] != 0;
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  double ml = n * sp[0] * sp[1] * sp[2] / 1000.0;
  if (rep && ml > 2500)
    snprintf(rep->warning, sizeof rep->warning,
             "foreground of %.0f ml: larger than a brain - skull present? (not stripped)", ml);
  return n ? 0 : TP_EEMPTY;
}

static int run_clus(const struct volume *img, const struct mask *dom, enum seg_method m, int k,
                    const struct seg_opts *o, struct mask *out, struct seg_report *rep, char *err, size_t errlen)
{
  int nthreads = o->lbf.nthreads;
  if (m == SEG_M_ACO) {
    struct aco_params ap;
    aco_params_default(&ap);
    ap.k = k;
    ap.seed = o->random_seed;
    ap.nthreads = nthreads;
    struct aco_result ar;
    int rc = aco_segment(img, dom, &ap, out, &ar, err, errlen);
    if (!rc && rep) {
      rep->aco_ran = 1;
      rep->aco = ar;
      rep->nclusters = k;
      for (int i = 0; i < k && i < 8; i++) rep->centres[i] = ar.centre[i];
    }
    return rc;
  }
  if (m == SEG_M_MRF) {
    struct mrf_params mp;
    mrf_params_default(&mp);
    mp.k = k;
    mp.nthreads = nthreads;
    struct mrf_result mr;
    int rc = mrf_segment(img, dom, &mp, out, &mr, err, errlen);
    if (!rc && rep) {
      rep->mrf_ran = 1;
      rep->mrf = mr;
      rep->nclusters = k;
      for (int i = 0; i < k && i < 8; i++) rep->centres[i] = mr.centre[i];
    }
    return rc;
  }
  if (m == SEG_M_FLICM) {
    struct flicm_params fp;
    flicm_params_default(&fp);
    fp.k = k;
    fp.nthreads = nthreads;
    struct flicm_result fr;
    int rc = flicm_segment(img, dom, &fp, out, &fr, err, errlen);
    if (!rc && rep) {
      rep->flicm_ran = 1;
      rep->flicm = fr;
      rep->nclusters = k;
      for (int i = 0; i < k && i < 8; i++) rep->centres[i] = fr.centre[i];
    }
    return rc;
  }
  struct clus_params cp;
  clus_params_default(&cp);
  cp.k = k;
  cp.method = m == SEG_M_FCM ? CLUS_FCM : m == SEG_M_KFCM ? CLUS_KFCM : CLUS_KMEANS;
  struct clus_result cr;
  int rc = clus_segment(img, dom, &cp, out, &cr, err, errlen);
  if (!rc && rep) {
    rep->nclusters = k;
    for (int i = 0; i < k && i < 8; i++) rep->centres[i] = cr.centre[i];
  }
  return rc;
}

/* mr-brain's LBF starts from the Potts-MRF when noise alone puts more than this share of a class
 * on the closest other class's side, else from K-means (profile_mr_brain) */
#define MR_START_NOISE_ERR 0.01

static int profile_mr_brain(const struct volume *img, const struct seg_opts *o, struct mask *out,
                            struct seg_report *rep, char *err, size_t errlen)
{
  struct mask dom = {0}, cdom = {0}, init = {0}, res = {0};
  struct volume crop = {0};
  int rc, lo[3], hi[3], margin[3] = {2, 2, 2};
  enum seg_method m = o->method == SEG_M_DEFAULT ? SEG_M_LBF : o->method;
  if (seg_method_is_seeded(m)) {
    return tp_fail(err, errlen, TP_EPROFILE, "mr-brain: method '%s' is not a tissue classifier",
                   seg_method_name(m));
  }
  rc = brain_domain(img, o->lbf.nthreads, &dom, rep);
  if (rc) { tp_fail(err, errlen, rc, "mr-brain: no brain region found"); goto fail; }
  rc = mask_bbox(dom.data, dom.dim, margin, lo, hi);
  if (rc) goto fail;
  if ((rc = crop_volume(img, lo, hi, 0, 0, &crop)) || (rc = crop_mask(&dom, lo, hi, &cdom))) goto fail;
  mask_free(&dom); /* the crop's copy is what the stages use */
  memcpy(rep->crop_lo, lo, sizeof lo);
  memcpy(rep->crop_hi, hi, sizeof hi);
  for (size_t v = 0; v < vol_nvox3(cdom.dim); v++) rep->domain_voxels += cdom.data[v];
  double t0 = clock_now();
  if (seg_method_is_threshold(m)) {
    rc = thr_segment(&crop, &cdom, thr_of(m), 3, &res, rep->thresholds, rep->fuzzy_abc);
    if (rc) goto fail;
  } else if (seg_method_is_cluster(m)) {
    rc = run_clus(&crop, &cdom, m, 3, o, &res, rep, err, errlen);
    if (rc) goto fail;
  } else {
    /* the start: K-means, or the Potts-MRF (mrf.h) where noise alone mislabels voxels. The
     * level set moves only where its band is, so specks of a start labelled voxel by voxel
     * stay deep inside a tissue; the MRF's prior removes them, but it also gives the
     * partial-volume voxels at every front to the class of their neighbourhood's majority
     * (a strip of one tissue a voxel or two wide closes, and a level set cannot reopen a phase
     * where its band has no front).
     * So the prior is used only when noise alone mixes the closest two classes: for Gaussian
     * noise of s.d. s and class means d s apart, Phi(-d/2) of each class falls on the other's
     * side (the Bayes error); above MR_START_NOISE_ERR the MRF starts (measured:
     * docs/algorithms.md) */
    rc = run_clus(&crop, &cdom, SEG_M_KMEANS, 3, o, &init, rep, err, errlen);
    if (rc) goto fail;
    double sd = lbf_noise_sd(&crop, cdom.data), gap = DBL_MAX;
    for (int c = 1; c < 3; c++) gap = fmin(gap, rep->centres[c] - rep->centres[c - 1]);
    double sep = sd > 0 ? gap / sd : DBL_MAX, noise_err = 0.5 * erfc(sep / (2.0 * sqrt(2.0)));
    rep->lbf_start = "kmeans";
    rep->start_noise_sd = sd;
    rep->start_separation = sep < DBL_MAX ? sep : 0;
    rep->start_noise_error = noise_err;
    if (noise_err > MR_START_NOISE_ERR) {
      mask_free(&init);
      rc = run_clus(&crop, &cdom, SEG_M_MRF, 3, o, &init, rep, err, errlen);
      if (rc) goto fail;
      rep->lbf_start = "mrf";
    }
    rep->init_seconds = clock_now() - t0;
    struct lbf_params p = o->lbf;
    p.variable_step = m == SEG_M_LBF;
    /* fits from the tissues' interiors: the partial-volume voxels at every front otherwise pull
     * each local mean toward its neighbours' and shift the GM/WM and CSF/GM boundaries (measured
     * on the phantoms: docs/algorithms.md, both variants) */
    if (p.fit_shrink < 0) p.fit_shrink = 1.5;
    /* the length weight in the noise's units (lbf.h), unless --nu gave one */
    struct lbf_params d;
    lbf_params_default(&d);
    if (p.nu == d.nu) p.nu_noise = LBF_NU_NOISE;
    p.img_scratch = 1; /* the crop is this profile's own copy */
    /* lengths in the finest axis's units (lbf.h): on 2-3 mm slices the curvature, the Laplacian
     * and the start's distances otherwise take a slice step for an in-plane one */
    p.spacing = 1;
    rc = lbfmp_segment(&crop, &cdom, &init, &p, &res, &rep->lbf, err, errlen);
    if (rc) goto fail;
    rep->lbf_ran = 1;
  }
  paste_mask(out, &res, lo);
  rc = 0;
fail:
  mask_free(&dom);
  mask_free(&cdom);
  mask_free(&init);
  mask_free(&res);
  vol_free(&crop);
  return rc;
}

/* ---- ct-organ ---- */

static int seed_voxel(const struct volume *img, const double lps[3], int vox[3], char *err, size_t errlen)
{
  double inv[4][4], q[3];
  if (vol_mat_invert(inv, img->ijk_to_lps)) return TP_EGEOMETRY;
  vol_mat_apply(inv, lps, q);
  for (int a = 0; a < 3; a++) {
    vox[a] = (int)lround(q[a]);
    if (vox[a] < 0 || vox[a] >= img->dim[a]) {
      return tp_fail(err, errlen, TP_ESEED, "seed (%.1f, %.1f, %.1f) mm is outside the volume", lps[0], lps[1], lps[2]);
    }
  }
  return 0;
}

#define CT_SOFT_LO -160.0
#define CT_SOFT_HI 240.0
#define SEED_SETTLE_MM 6.0           /* the retry's search radius (three quarters of the 8 mm depth a
                                      * seed is asked to have) */
#define SEED_SETTLE_MIN_VOXELS 1000  /* a region smaller than this (1-8 ml) grew no organ */

/* The voxel within r_mm of sv whose seed ball's majority tissue (rg's local means near the ball's
 * median: rgrow_seed_stats, robust) is the most uniform, its mean inside the soft-tissue window
 * (ties: the nearer), into s2: the retry grows from there with those statistics (rg->seed_robust).
 * Robust because on a coarse grid every ball within r_mm of a seed on a thin structure still holds
 * some of it (on a 5 mm grid the 19-voxel ball reaches 7 mm, the candidates lie one voxel from the
 * seed), and the mean and s.d. of the whole ball then span both tissues again. Returns its distance
 * from sv in mm (0: sv itself) or TP_ENOMEM */
static double settle_seed(const struct volume *img, const int sv[3], double r_mm, const struct rgrow_params *rg,
                          int s2[3])
{
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  const int *n = img->dim;
  float *lm = malloc(sizeof(float) * vol_nvox3(n));
  if (!lm || rgrow_local_means(img, rg, lm)) {
    free(lm);
    return TP_ENOMEM;
  }
  int rv[3];
  for (int a = 0; a < 3; a++) rv[a] = (int)floor(r_mm / sp[a]);
  double best = HUGE_VAL, bestd = 0;
  memcpy(s2, sv, 3 * sizeof *s2);
  for (int dz = -rv[2]; dz <= rv[2]; dz++)
    for (int dy = -rv[1]; dy <= rv[1]; dy++)
      for (int dx = -rv[0]; dx <= rv[0]; dx++) {
        int c[3] = {sv[0] + dx, sv[1] + dy, sv[2] + dz};
        double d = sqrt(dx * sp[0] * dx * sp[0] + dy * sp[1] * dy * sp[1] + dz * sp[2] * dz * sp[2]);
        if (d > r_mm || c[0] < 0 || c[1] < 0 || c[2] < 0 || c[0] >= n[0] || c[1] >= n[1] || c[2] >= n[2]) continue;
        double m, sd;
        if (rgrow_seed_stats(lm, n, sp, NULL, c, rg->seed_radius_mm, 1, &m, &sd)) {
          free(lm);
          return TP_ENOMEM;
        }
        if (m < CT_SOFT_LO || m > CT_SOFT_HI) continue;
        if (sd < best - 1e-9 || (fabs(sd - best) <= 1e-9 && d < bestd)) {
          best = sd;
          bestd = d;
          memcpy(s2, c, sizeof c);
        }
      }
  free(lm);
  return bestd;
}

/* 1 if voxel c lies in the closing of region m by a ball of r_mm (every voxel within r_mm of c
 * lies within r_mm of m: no ball of that radius holds c and misses m), 0 if not, or TP_ENOMEM.
 * The retry's region must close over the way back to the seed given: around a seed on a band or
 * a vessel inside the organ it does (the organ lies on both sides); a region of the structure
 * beside the organ, which a seed near the organ's edge may be moved into, does not hold a seed
 * clicked in the organ in its closing (it does not reach around it) */
static int encloses(const struct mask *m, const int c[3], double r_mm)
{
  const int *n = m->dim;
  size_t N = vol_nvox3(n);
  double sp[3];
  vol_spacing(m->ijk_to_lps, sp);
  uint8_t *out = malloc(N);
  float *d2 = malloc(sizeof(float) * N);
  int rc = TP_ENOMEM;
  if (!out || !d2) goto fail;
  for (size_t v = 0; v < N; v++) out[v] = !m->data[v];
  if ((rc = organ_edt2(out, n, sp, d2))) goto fail; /* squared distance to the region */
  int rv[3];
  for (int a = 0; a < 3; a++) rv[a] = (int)floor(r_mm / sp[a]);
  double lim = r_mm * r_mm * (1 + 1e-6);
  rc = 1;
  for (int dz = -rv[2]; dz <= rv[2] && rc; dz++)
    for (int dy = -rv[1]; dy <= rv[1] && rc; dy++)
      for (int dx = -rv[0]; dx <= rv[0] && rc; dx++) {
        int x = c[0] + dx, y = c[1] + dy, z = c[2] + dz;
        if (x < 0 || y < 0 || z < 0 || x >= n[0] || y >= n[1] || z >= n[2]) continue;
        if (dx * sp[0] * dx * sp[0] + dy * sp[1] * dy * sp[1] + dz * sp[2] * dz * sp[2] > lim) continue;
        if (d2[((size_t)z * n[1] + y) * n[0] + x] > lim) rc = 0;
      }
fail:
  free(out);
  free(d2);
  return rc;
}

static int profile_ct_organ(const struct volume *img, const struct seg_opts *o, struct mask *out,
                            struct seg_report *rep, char *err, size_t errlen)
{
  struct mask res = {0};
  struct volume crop = {0};
  int rc, sv[3];
  enum seg_method m = o->method == SEG_M_DEFAULT ? SEG_M_LBF : o->method;
  if (!o->has_seed) {
    return tp_fail(err, errlen, TP_ESEED, "ct-organ needs --seed-mm x,y,z (LPS mm)");
  }
  if ((rc = seed_voxel(img, o->seed_lps, sv, err, errlen))) return rc;
  memcpy(rep->seed_voxel, sv, sizeof sv);
  size_t N = vol_nvox3(img->dim);
  size_t s = ((size_t)sv[2] * img->dim[1] + sv[1]) * img->dim[0] + sv[0];
  {
    /* an organ is soft tissue: a seed in air, fat or bone (the mean of its 3 x 3 in-plane
     * neighbourhood outside the soft-tissue window) names no organ, and growing from it would
     * return a body-sized or empty region instead of an error */
    double sum = 0;
    int n = 0;
    for (int dj = -1; dj <= 1; dj++)
      for (int di = -1; di <= 1; di++) {
        int i = sv[0] + di, j = sv[1] + dj;
        if (i < 0 || j < 0 || i >= img->dim[0] || j >= img->dim[1]) continue;
        sum += img->data[((size_t)sv[2] * img->dim[1] + j) * img->dim[0] + i];
        n++;
      }
    double hu = sum / n;
    if (!(hu >= CT_SOFT_LO && hu <= CT_SOFT_HI))
      return tp_fail(err, errlen, TP_ESEED,
                     "seed (%.1f, %.1f, %.1f) mm is at %.0f HU, outside the soft-tissue window %.0f..%.0f HU: "
                     "not inside an organ", o->seed_lps[0], o->seed_lps[1], o->seed_lps[2], hu, CT_SOFT_LO, CT_SOFT_HI);
  }
  if (seg_method_is_cluster(m) || seg_method_is_threshold(m)) {
    /* baseline: classes of the soft-tissue window, the seed's class, its connected part */
    int full_lo[3] = {0, 0, 0};
    rc = crop_volume(img, full_lo, img->dim, CT_SOFT_LO, CT_SOFT_HI, &crop);
    if (rc) goto fail;
    if (seg_method_is_threshold(m))
      rc = thr_segment(&crop, NULL, thr_of(m), 3, &res, rep->thresholds, rep->fuzzy_abc);
    else
      rc = run_clus(&crop, NULL, m, 3, o, &res, rep, err, errlen);
    if (rc) goto fail;
    uint8_t c = res.data[s];
    for (size_t v = 0; v < N; v++) out->data[v] = res.data[v] == c;
    if ((rc = seg_keep_component(out, s)) || (rc = seg_fill_holes(out))) goto fail;
    goto done;
  }
  if (m == SEG_M_WATERSHED) {
    /* the soft-tissue window first: bone and air edges would otherwise dominate the gradient */
    struct wshed_params wp;
    wshed_params_default(&wp);
    wp.lo = CT_SOFT_LO;
    wp.hi = CT_SOFT_HI;
    wp.nthreads = o->lbf.nthreads;
    if ((rc = wshed_segment(img, sv, &wp, &res, NULL, err, errlen))) goto fail;
    memcpy(out->data, res.data, N);
    if ((rc = seg_keep_component(out, s)) || (rc = seg_fill_holes(out))) goto fail;
    goto done;
  }
  if (m == SEG_M_GRAPHCUT) {
    /* the soft-tissue window first, as for the watershed */
    struct gcut_params gp;
    gcut_params_default(&gp);
    gp.lo = CT_SOFT_LO;
    gp.hi = CT_SOFT_HI;
    gp.nthreads = o->lbf.nthreads;
    if ((rc = gcut_segment(img, sv, &gp, &res, NULL, err, errlen))) goto fail;
    memcpy(out->data, res.data, N);
    if ((rc = seg_keep_component(out, s)) || (rc = seg_fill_holes(out))) goto fail;
    goto done;
  }
  struct organ_params op;
  organ_params_default(&op);
  op.rg.k = o->rg_k;
  op.rg.min_tol = o->rg_tol;
  op.rg.mean_radius_mm = o->rg_radius_mm;
  /* --open-layers N: the smallest opening radius, N in-plane voxels */
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  op.open_min_mm = o->open_layers * fmin(sp[0], sp[1]);
  if (op.open_min_mm <= 0) op.open_min_mm = 0.5 * fmin(sp[0], sp[1]);
  op.win_lo = CT_SOFT_LO;
  op.win_hi = CT_SOFT_HI;
  op.refine = m != SEG_M_REGION;
  op.min_mean = ORGAN_MIN_HU;
  op.lbf = o->lbf;
  op.lbf.variable_step = m != SEG_M_LBF_CONST;
  struct organ_stats ost;
  int click[3] = {sv[0], sv[1], sv[2]}; /* the seed given, before a retry moves sv */
  for (int attempt = 0;; attempt++) {
    rc = organ_segment(img, sv, &op, &res, &ost, err, errlen);
    if (rc) goto fail;
    memcpy(out->data, res.data, N);
    mask_free(&res);
    rep->organ_ran = 1;
    rep->organ = ost;
    rep->init_seconds = ost.seconds_grow + ost.seconds_open;
    if (ost.lbf_ran) {
      rep->lbf_ran = 1;
      rep->lbf = ost.lbf;
      memcpy(rep->crop_lo, ost.crop_lo, sizeof ost.crop_lo);
      memcpy(rep->crop_hi, ost.crop_hi, sizeof ost.crop_hi);
      rep->domain_voxels = ost.band_voxels;
    }
    rc = organ_plausible(img, out, rep, err, errlen);
    /* a seed on a small structure inside the organ (a dark band, a vessel's wall: its first
     * statistics span two tissues) grows a band that floods the body, or none at all; a user
     * would click again beside it. One retry from the voxel within SEED_SETTLE_MM whose ball's
     * majority tissue is the most uniform (stays inside an organ for a seed deeper than that); a
     * seed whose growth ended well is never moved, and the retry's result is judged by the same
     * checks and must close around the seed given (encloses: not the structure beside it) */
    long long n = 0;
    for (size_t v = 0; v < N; v++) n += out->data[v] != 0;
    if (attempt > 0) {
      int e = rc ? 0 : encloses(out, click, rep->seed_moved_mm);
      if (e < 0) { rc = e; goto fail; }
      if (!rc && !e)
        rc = tp_fail(err, errlen, TP_ESEG, "the seed (%.1f, %.1f, %.1f) mm was moved %.1f mm (%s) and the region grown "
                     "from there does not close around it: it is the structure beside the organ, not the organ; "
                     "is the seed inside the organ, away from its edge?", o->seed_lps[0], o->seed_lps[1],
                     o->seed_lps[2], rep->seed_moved_mm, rep->seed_retry);
      break;
    }
    int flooded = rc == TP_ESEG && rep->organ_body_fraction > ORGAN_MAX_BODY;
    int none = !rc && n < SEED_SETTLE_MIN_VOXELS;
    if (!(flooded || none)) break;
    int s2[3];
    double moved = settle_seed(img, sv, SEED_SETTLE_MM, &op.rg, s2);
    if (moved < 0) { rc = (int)moved; goto fail; }
    if (moved == 0) break;
    op.rg.seed_robust = 1;
    snprintf(rep->seed_retry, sizeof rep->seed_retry, "%s", flooded ? "the first growth flooded the body"
                                                                    : "the first growth stopped at the seed");
    rep->seed_moved_mm = moved;
    memcpy(sv, s2, sizeof sv);
    memcpy(rep->seed_voxel, sv, sizeof sv);
    memset(out->data, 0, N);
  }
  goto fail;
done:
  rc = organ_plausible(img, out, rep, err, errlen);
fail:
  mask_free(&res);
  vol_free(&crop);
  return rc;
}

/* ---- ct-bone ---- */

#define CT_BONE_LO -200.0
#define CT_BONE_HI 1200.0
#define CT_BONE_CONV_TOL 5e-3 /* the LBF's convergence tolerance here (see its use) */

static int profile_ct_bone(const struct volume *img, const struct seg_opts *o, struct mask *out,
                           struct seg_report *rep, char *err, size_t errlen)
{
  struct mask b0 = {0}, band = {0}, cband = {0}, cb0 = {0}, res = {0};
  struct volume crop = {0};
  int rc, lo[3], hi[3], margin[3] = {1, 1, 1};
  enum seg_method m = o->method == SEG_M_DEFAULT ? SEG_M_LBF : o->method;
  size_t N = vol_nvox3(img->dim);
  double sp[3];
  vol_spacing(img->ijk_to_lps, sp);
  if (seg_method_is_seeded(m)) {
    return tp_fail(err, errlen, TP_EPROFILE, "ct-bone: method '%s' is not supported (use ct-organ)",
                   seg_method_name(m));
  }
  if ((rc = mask_alloc(&b0, img->dim))) return rc;
  vol_mat_copy(b0.ijk_to_lps, img->ijk_to_lps);
  double t = o->bone_hu;
  if (seg_method_is_threshold(m) || seg_method_is_cluster(m)) {
    /* the threshold from the method, on voxels above -200 HU (the body, not the air) */
    struct mask body = {0};
    if ((rc = mask_alloc(&body, img->dim))) goto fail;
    for (size_t v = 0; v < N; v++) body.data[v] = img->data[v] > -200;
    if (seg_method_is_threshold(m)) {
      double th[2];
      rc = thr_find(img, &body, thr_of(m), 3, th, rep->fuzzy_abc);
      t = th[1];
      rep->thresholds[0] = th[0];
      rep->thresholds[1] = th[1];
    } else {
      struct mask cl = {0};
      rc = run_clus(img, &body, m, 3, o, &cl, rep, err, errlen);
      if (!rc) t = 0.5 * (rep->centres[1] + rep->centres[2]);
      mask_free(&cl);
    }
    mask_free(&body);
    if (rc) goto fail;
  }
  for (size_t v = 0; v < N; v++) b0.data[v] = img->data[v] >= t;
  if (m == SEG_M_LBF || m == SEG_M_LBF_CONST) {
    double mins = fmin(sp[0], fmin(sp[1], sp[2]));
    if ((rc = boundary_band(&b0, (int)ceil(o->band_mm / mins), o->lbf.nthreads, &band))) goto fail;
    if ((rc = mask_bbox(band.data, band.dim, margin, lo, hi))) goto fail;
    memcpy(rep->crop_lo, lo, sizeof lo);
    memcpy(rep->crop_hi, hi, sizeof hi);
    if ((rc = crop_volume(img, lo, hi, CT_BONE_LO, CT_BONE_HI, &crop)) ||
        (rc = crop_mask(&band, lo, hi, &cband)) || (rc = crop_mask(&b0, lo, hi, &cb0)))
      goto fail;
    for (size_t v = 0; v < vol_nvox3(cband.dim); v++) rep->domain_voxels += cband.data[v];
    struct lbf_params p = o->lbf;
    p.variable_step = m == SEG_M_LBF;
    p.lo = CT_BONE_LO;
    p.hi = CT_BONE_HI;
    /* converged at Dice 0.995 over the window, unless --conv-tol gave one: the thin cortex keeps
     * ~100 rim voxels an iteration flickering (0.5 % of the bone over 10 iterations at 48
     * iterations, 0.2 % only at 94: docs/algorithms.md), and 94 iterations would take the
     * 512x512x300 CT past its 60 s bar */
    struct lbf_params d;
    lbf_params_default(&d);
    if (p.conv_tol == d.conv_tol) p.conv_tol = CT_BONE_CONV_TOL;
    p.img_scratch = 1; /* the crop is this profile's own copy */
    rc = lbf_segment(&crop, &cband, &cb0, &p, &res, &rep->lbf, err, errlen);
    if (rc) goto fail;
    rep->lbf_ran = 1;
    /* outside the band the start stands */
    for (size_t v = 0; v < vol_nvox3(res.dim); v++)
      if (!cband.data[v]) res.data[v] = cb0.data[v];
    memcpy(out->data, b0.data, N);
    paste_mask(out, &res, lo);
  } else {
    memcpy(out->data, b0.data, N);
  }
  /* the marrow (often below the threshold) inside each closed cortical ring */
  if ((rc = fill_holes_2d(out))) goto fail;
  double vox_mm3 = sp[0] * sp[1] * sp[2];
  rc = seg_remove_small(out, (size_t)ceil(o->min_component_mm3 / vox_mm3));
  if (rc < 0) goto fail;
  rep->components_removed = rc;
  rc = 0;
fail:
  mask_free(&b0);
  mask_free(&band);
  mask_free(&cband);
  mask_free(&cb0);
  mask_free(&res);
  vol_free(&crop);
  return rc;
}

/* ---- generic ---- */

static int profile_generic(const struct volume *img, const struct seg_opts *o, struct mask *out,
                           struct seg_report *rep, char *err, size_t errlen)
{
  struct mask init = {0}, res = {0};
  enum seg_method m = o->method == SEG_M_DEFAULT ? SEG_M_LBF : o->method;
  size_t N = vol_nvox3(img->dim);
  int rc;
  if (m == SEG_M_REGION) {
    int sv[3];
    if (!o->has_seed) {
      return tp_fail(err, errlen, TP_ESEED, "method 'region' needs --seed-mm x,y,z");
    }
    if ((rc = seed_voxel(img, o->seed_lps, sv, err, errlen))) return rc;
    struct rgrow_params rp;
    rgrow_params_default(&rp);
    rc = rgrow_segment(img, NULL, sv, &rp, &res, NULL, NULL, NULL, err, errlen);
    if (!rc) memcpy(out->data, res.data, N);
    mask_free(&res);
    return rc;
  }
  if (m == SEG_M_WATERSHED || m == SEG_M_GRAPHCUT) {
    int sv[3];
    if (!o->has_seed) return tp_fail(err, errlen, TP_ESEED, "method '%s' needs --seed-mm x,y,z", seg_method_name(m));
    if ((rc = seed_voxel(img, o->seed_lps, sv, err, errlen))) return rc;
    if (m == SEG_M_WATERSHED) {
      struct wshed_params wp;
      wshed_params_default(&wp);
      wp.nthreads = o->lbf.nthreads;
      rc = wshed_segment(img, sv, &wp, &res, NULL, err, errlen);
    } else {
      struct gcut_params gp;
      gcut_params_default(&gp);
      gp.nthreads = o->lbf.nthreads;
      /* no star-shape prior in generic: a region of any shape (white matter: Dice 0.51 with the
       * prior, 0.88 without on phantom group2), where an organ about its seed is star-shaped */
      gp.star = 0;
      rc = gcut_segment(img, sv, &gp, &res, NULL, err, errlen);
    }
    if (!rc) {
      memcpy(out->data, res.data, N);
      rc = seg_fill_holes(out);
    }
    mask_free(&res);
    return rc;
  }
  if (seg_method_is_cluster(m))
    rc = run_clus(img, NULL, m, 2, o, &init, rep, err, errlen);
  else
    rc = thr_segment(img, NULL, seg_method_is_threshold(m) ? thr_of(m) : THR_OTSU, 2, &init, rep->thresholds,
                     rep->fuzzy_abc);
  if (rc) goto fail;
  for (size_t v = 0; v < N; v++) init.data[v] = init.data[v] == 2;
  if ((m == SEG_M_LBF || m == SEG_M_LBF_CONST) && img->dim[3] <= 1) {
    /* The LBF start: the same threshold applied to the image smoothed with a 1-voxel Gaussian.
     * On a noisy image the raw threshold's start is speckled, every speckle carries its own
     * band, and the band becomes the whole volume; the smoothed start is the region's surface. */
    struct gauss_kernel k[3];
    float *sm = malloc(sizeof(float) * N);
    if (!sm) { rc = TP_ENOMEM; goto fail; }
    memcpy(sm, img->data, sizeof(float) * N);
    float *f1[1] = {sm};
    for (int a = 0; a < 3; a++) gauss_kernel_make(img->dim[a] >= 8 ? 1.0 : 0.0, 3.0, &k[a]);
    rc = gauss_smooth(f1, 1, img->dim, k, o->lbf.nthreads);
    if (!rc)
      for (size_t v = 0; v < N; v++) init.data[v] = sm[v] >= rep->thresholds[0];
    free(sm);
    if (rc) goto fail;
  }
  if (m == SEG_M_LBF || m == SEG_M_LBF_CONST) {
    struct lbf_params p = o->lbf;
    p.variable_step = m == SEG_M_LBF;
    rc = lbf_segment(img, NULL, &init, &p, &res, &rep->lbf, err, errlen);
    if (rc) goto fail;
    rep->lbf_ran = 1;
    memcpy(out->data, res.data, N);
  } else {
    memcpy(out->data, init.data, N);
  }
  rc = 0;
fail:
  mask_free(&init);
  mask_free(&res);
  return rc;
}

int seg_run(const struct volume *img, const struct seg_opts *o, struct mask *out,
            struct seg_report *rep, char *err, size_t errlen)
{
  struct seg_report local;
  if (!rep) rep = &local;
  memset(rep, 0, sizeof *rep);
  memset(out, 0, sizeof *out);
  double t0 = clock_now();
  if (!img->data || img->dim[3] > 1) {
    return tp_fail(err, errlen, TP_EINVAL, "segment: a 3-D volume is required");
  }
  rep->profile = seg_profile_name(o->profile);
  rep->method = seg_method_name(o->method);
  int rc = mask_alloc(out, img->dim);
  if (rc) return rc;
  vol_mat_copy(out->ijk_to_lps, img->ijk_to_lps);
  switch (o->profile) {
  case SEG_MR_BRAIN: rc = profile_mr_brain(img, o, out, rep, err, errlen); break;
  case SEG_CT_ORGAN: rc = profile_ct_organ(img, o, out, rep, err, errlen); break;
  case SEG_CT_BONE: rc = profile_ct_bone(img, o, out, rep, err, errlen); break;
  case SEG_GENERIC: rc = profile_generic(img, o, out, rep, err, errlen); break;
  default: rc = TP_EPROFILE;
  }
  if (rc) {
    if (err && !err[0]) tp_fail(err, errlen, rc, "%s", tp_strerror(rc));
    mask_free(out);
    return rc;
  }
  size_t N = vol_nvox3(img->dim), fg = 0;
  for (size_t v = 0; v < N; v++) {
    rep->label_voxels[out->data[v] < 4 ? out->data[v] : 3]++;
    fg += out->data[v] != 0;
  }
  rep->total_seconds = clock_now() - t0;
  if (!fg) {
    mask_free(out);
    return tp_fail(err, errlen, TP_EEMPTY, "segment: the result is empty");
  }
  return 0;
}
