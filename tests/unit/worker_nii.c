/* Tests of worker/io/nii.c: float32 and int16 round trips (.nii and .nii.gz, 3-D and 4-D) with
 * oblique geometries, the LPS<->RAS flip at the file boundary checked on raw header bytes, the qform
 * path (sform_code patched to 0) reproducing the matrix for proper and improper rotations and near
 * a half turn, int16 rounding/clamping and nii_fits_int16, masks, and the refusals (missing file,
 * junk, truncated data, label values out of range), and a full disk's error in the system's words. The comparison with nibabel on the shared
 * NIfTI files is tests/data/volume_nii.py. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "nii.h"
#include "vol.h"
#include "tp_err.h"
#include "tp_test.h"

static void path(char *p, size_t n, const char *name) { snprintf(p, n, "%s/%s", tp_test_dir(), name); }

/* rotation from axis-angle, times spacings, plus translation */
static void geometry(double m[4][4], double ax, double ay, double az, double ang, const double sp[3], int flip)
{
  double l = sqrt(ax * ax + ay * ay + az * az), x = ax / l, y = ay / l, z = az / l, c = cos(ang), s = sin(ang), t = 1 - c;
  double r[3][3] = {{t * x * x + c, t * x * y - s * z, t * x * z + s * y},
                    {t * x * y + s * z, t * y * y + c, t * y * z - s * x},
                    {t * x * z - s * y, t * y * z + s * x, t * z * z + c}};
  vol_mat_identity(m);
  for (int a = 0; a < 3; a++)
    for (int b = 0; b < 3; b++) m[a][b] = r[a][b] * sp[b] * (flip && b == 2 ? -1 : 1);
  m[0][3] = -12.5;
  m[1][3] = 101.25;
  m[2][3] = -730.0;
}

static void fill(struct volume *v, int dims0, int dims1, int dims2, int dims3, int integral)
{
  int d[4] = {dims0, dims1, dims2, dims3};
  assert_int_equal(vol_alloc(v, d), 0);
  size_t n = vol_nvox3(v->dim) * (size_t)v->dim[3];
  for (size_t i = 0; i < n; i++) v->data[i] = integral ? (float)((int)(i * 7919 % 4001) - 2000) : (float)sin((double)i) * 1000.0f;
}

static void assert_mat_near(const double a[4][4], const double b[4][4], double tol)
{
  for (int r = 0; r < 4; r++)
    for (int c = 0; c < 4; c++) assert_float_equal(a[r][c], b[r][c], tol);
}

static void test_roundtrip(void **state)
{
  (void)state;
  const char *names[4] = {"f.nii", "f.nii.gz", "i.nii", "i4.nii.gz"};
  for (int t = 0; t < 4; t++) {
    struct volume v, w;
    char p[128], err[256];
    int integral = t >= 2;
    fill(&v, 7, 5, 3, t == 3 ? 4 : 1, integral);
    double sp[3] = {0.7, 1.3, 2.5};
    geometry(v.ijk_to_lps, 1, 2, 3, 0.4 + t, sp, t & 1);
    path(p, sizeof p, names[t]);
    if (integral) assert_true(nii_fits_int16(&v));
    assert_int_equal(nii_write_volume(p, &v, integral ? NII_INT16 : NII_FLOAT32, err, sizeof err), 0);
    assert_int_equal(nii_read_volume(p, &w, err, sizeof err), 0);
    assert_memory_equal(v.dim, w.dim, sizeof v.dim);
    assert_memory_equal(v.data, w.data, vol_nvox3(v.dim) * (size_t)v.dim[3] * sizeof(float));
    assert_mat_near(v.ijk_to_lps, w.ijk_to_lps, 1e-4); /* sform is float32 */
    vol_free(&v);
    vol_free(&w);
  }
}

static void test_ras_on_disk(void **state)
{
  (void)state;
  struct volume v;
  char p[128], err[256];
  fill(&v, 2, 2, 2, 1, 1);
  double m[4][4] = {{2, 0, 0, 10}, {0, 3, 0, 20}, {0, 0, 4, 30}, {0, 0, 0, 1}};
  vol_mat_copy(v.ijk_to_lps, m);
  path(p, sizeof p, "ras.nii");
  assert_int_equal(nii_write_volume(p, &v, NII_INT16, err, sizeof err), 0);
  FILE *f = fopen(p, "rb");
  uint8_t h[352];
  assert_int_equal(fread(h, 1, 352, f), 352);
  fclose(f);
  float srow[12], vox;
  int16_t code[2], dtype;
  memcpy(srow, h + 280, 48);
  memcpy(code, h + 252, 4);
  memcpy(&dtype, h + 70, 2);
  memcpy(&vox, h + 108, 4);
  /* RAS = diag(-1, -1, 1) LPS */
  const float want[12] = {-2, 0, 0, -10, 0, -3, 0, -20, 0, 0, 4, 30};
  for (int i = 0; i < 12; i++) assert_float_equal(srow[i], want[i], 0);
  assert_int_equal(code[0], 1);
  assert_int_equal(code[1], 1);
  assert_int_equal(dtype, NII_INT16);
  assert_float_equal(vox, 352, 0);
  assert_memory_equal(h + 344, "n+1\0", 4);
  vol_free(&v);
}

/* qform only: patch sform_code to 0 in an uncompressed file, read back */
static void test_qform_path(void **state)
{
  (void)state;
  const struct { double ax, ay, az, ang; int flip; } cases[] = {
    {0, 0, 1, 0, 0}, {1, 2, 3, 0.7, 0}, {1, 2, 3, 0.7, 1}, {0.2, -1, 0.5, 2.9, 0},
    /* a half turn about z after the LPS->RAS flip is the identity in RAS: a = 1; and a plane whose RAS
     * rotation is a half turn (the dicom-ts case), where float rounding used to tilt the qform */
    {0, 0, 1, M_PI, 0}, {1, 0, 0, 0.10836, 0},
  };
  for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
    struct volume v, w;
    char p[128], err[256];
    fill(&v, 3, 3, 3, 1, 1);
    double sp[3] = {3.25, 3.25, 3.6};
    geometry(v.ijk_to_lps, cases[c].ax, cases[c].ay, cases[c].az, cases[c].ang, sp, cases[c].flip);
    path(p, sizeof p, "q.nii");
    assert_int_equal(nii_write_volume(p, &v, NII_INT16, err, sizeof err), 0);
    FILE *f = fopen(p, "r+b");
    int16_t zero = 0;
    fseek(f, 254, SEEK_SET);
    fwrite(&zero, 2, 1, f);
    fclose(f);
    assert_int_equal(nii_read_volume(p, &w, err, sizeof err), 0);
    assert_mat_near(v.ijk_to_lps, w.ijk_to_lps, 2e-5 * 3.6 + 1e-5);
    vol_free(&v);
    vol_free(&w);
  }
}

static void test_int16_rounding(void **state)
{
  (void)state;
  struct volume v, w;
  char p[128], err[256];
  fill(&v, 4, 1, 1, 1, 0);
  const float in[4] = {1.4f, -2.6f, 40000.0f, -40000.0f};
  memcpy(v.data, in, sizeof in);
  assert_false(nii_fits_int16(&v));
  path(p, sizeof p, "r.nii");
  assert_int_equal(nii_write_volume(p, &v, NII_INT16, err, sizeof err), 0);
  assert_int_equal(nii_read_volume(p, &w, err, sizeof err), 0);
  const float want[4] = {1, -3, 32767, -32768};
  for (int i = 0; i < 4; i++) assert_float_equal(w.data[i], want[i], 0);
  v.data[0] = 1;
  v.data[1] = -3;
  v.data[2] = 32767;
  v.data[3] = -32768;
  assert_true(nii_fits_int16(&v));
  v.data[2] = 32768;
  assert_false(nii_fits_int16(&v));
  assert_int_equal(nii_write_volume(p, &v, NII_UINT8, err, sizeof err), TP_EINVAL);
  vol_free(&v);
  vol_free(&w);
}

static void test_mask(void **state)
{
  (void)state;
  struct mask m, r;
  struct volume v;
  char p[128], err[256];
  int d[3] = {5, 4, 3};
  assert_int_equal(mask_alloc(&m, d), 0);
  for (size_t i = 0; i < 60; i++) m.data[i] = (uint8_t)(i % 4 == 0 ? 0 : i);
  double sp[3] = {1, 1, 2};
  geometry(m.ijk_to_lps, 0, 1, 0, 0.3, sp, 0);
  path(p, sizeof p, "m.nii.gz");
  assert_int_equal(nii_write_mask(p, &m, NULL, err, sizeof err), 0);
  assert_int_equal(nii_read_mask(p, &r, err, sizeof err), 0);
  assert_memory_equal(m.data, r.data, 60);
  assert_mat_near(m.ijk_to_lps, r.ijk_to_lps, 1e-5);
  mask_free(&r);
  /* a float volume with a 1.5 is not a label image */
  fill(&v, 2, 2, 1, 1, 0);
  v.data[0] = 1.5f;
  path(p, sizeof p, "notlabel.nii");
  assert_int_equal(nii_write_volume(p, &v, NII_FLOAT32, err, sizeof err), 0);
  assert_int_equal(nii_read_mask(p, &r, err, sizeof err), TP_ENIFTI);
  assert_null(r.data);
  vol_free(&v);
  mask_free(&m);
  mask_free(&m); /* double free is a no-op */
}

static void test_refusals(void **state)
{
  (void)state;
  struct volume v, w;
  char p[128], err[256];
  path(p, sizeof p, "missing.nii");
  assert_int_equal(nii_read_volume(p, &w, err, sizeof err), TP_ENOENT);
  path(p, sizeof p, "junk.nii");
  FILE *f = fopen(p, "wb");
  for (int i = 0; i < 400; i++) fputc(i * 31, f);
  fclose(f);
  assert_int_equal(nii_read_volume(p, &w, err, sizeof err), TP_ENIFTI);
  assert_non_null(strstr(err, "junk.nii"));
  /* truncated data */
  fill(&v, 10, 10, 10, 1, 1);
  path(p, sizeof p, "t.nii");
  assert_int_equal(nii_write_volume(p, &v, NII_INT16, err, sizeof err), 0);
  assert_int_equal(truncate(p, 352 + 1000), 0);
  assert_int_equal(nii_read_volume(p, &w, err, sizeof err), TP_ENIFTI);
  assert_null(w.data);
  /* unwritable path */
  assert_int_equal(nii_write_volume("/nonexistent-dir/x.nii", &v, NII_INT16, err, sizeof err), TP_EIO);
  vol_free(&v);
}

/* A write that fails says the system's reason: a full disk is "No space left on device", in each
 * writer (the streaming one, a whole volume, a mask; .nii and .nii.gz). /dev/full through a symlink:
 * the writers remove their failed output, and that removes the link, never the device. */
static void test_full_disk(void **state)
{
  (void)state;
  if (access("/dev/full", W_OK) != 0) skip();
  struct volume v;
  struct mask m;
  char p[128], err[256];
  fill(&v, 40, 40, 40, 1, 1);
  int d[3] = {40, 40, 40};
  assert_int_equal(mask_alloc(&m, d), 0);
  for (size_t i = 0; i < 64000; i++) m.data[i] = (uint8_t)(i % 3);
  static const char *const names[] = {"full.nii", "full.nii.gz"};
  for (int k = 0; k < 2; k++) {
    path(p, sizeof p, names[k]);
    for (int w = 0; w < 3; w++) {
      assert_int_equal(symlink("/dev/full", p), 0);
      int rc = w == 0   ? nii_write_volume(p, &v, NII_INT16, err, sizeof err)
               : w == 1 ? nii_write_volume(p, &v, NII_FLOAT32, err, sizeof err)
                        : nii_write_mask(p, &m, NULL, err, sizeof err);
      assert_int_equal(rc, TP_EIO);
      assert_non_null(strstr(err, "No space left on device"));
      assert_non_null(strstr(err, names[k]));
      unlink(p); /* the link, when the writer did not remove it */
    }
  }
  vol_free(&v);
  mask_free(&m);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_roundtrip),   cmocka_unit_test(test_ras_on_disk), cmocka_unit_test(test_qform_path),
    cmocka_unit_test(test_int16_rounding), cmocka_unit_test(test_mask),     cmocka_unit_test(test_refusals),
    cmocka_unit_test(test_full_disk),
  };
  return cmocka_run_group_tests(tests, tp_test_dir_setup, tp_test_dir_teardown);
}
