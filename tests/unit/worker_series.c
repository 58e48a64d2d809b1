/* needs: shared-data (../shared/data or $TP_SHARED; tests/run.sh skips this program without it) */
/* Unit tests for worker/dicom/series.c and dcm.cc on the shared data ($TP_SHARED, default
 * ../shared/data from the project root): the loader API other modules use (series_load_volume),
 * geometry against the files' own IPP/IOP/PixelSpacing read back through dcm.h, the same volume
 * whatever the order of the inputs, a removed slice refused (TP_ESPACING) or linearly resampled,
 * stacks of the GE fMRI series, dcm_read_mem equal to dcm_read_file, and the refusals. The
 * synthetic cases (tilt, stacks by each attribute, pixel formats, multi-frame) are in
 * tests/data/volume_series.py; the comparisons with dcm2niix in tests/data/volume_ref.py. */
#include <dirent.h>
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

#include "dcm.h"
#include "series.h"
#include "vol.h"
#include "tp_err.h"
#include "tp_test.h"


/* the *.dcm files of a directory, sorted by name; caller frees */
static int list_dir(const char *dir, char ***out)
{
  DIR *d = opendir(dir);
  assert_non_null(d);
  char **v = NULL;
  int n = 0;
  struct dirent *e;
  while ((e = readdir(d))) {
    if (e->d_name[0] == '.') continue;
    v = realloc(v, (size_t)(n + 1) * sizeof *v);
    size_t l = strlen(dir) + strlen(e->d_name) + 2;
    v[n] = malloc(l);
    snprintf(v[n++], l, "%s/%s", dir, e->d_name);
  }
  closedir(d);
  *out = v;
  return n;
}
static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }
static void free_list(char **v, int n)
{
  for (int i = 0; i < n; i++) free(v[i]);
  free(v);
}

static void test_brain_geometry(void **state)
{
  (void)state;
  struct volume v;
  char err[512];
  const char *in[1] = {tp_test_data("mr-brain/dicom")};
  assert_int_equal(series_load_volume(in, 1, &v, err, sizeof err), 0);
  assert_int_equal(v.dim[0], 142); /* Columns */
  assert_int_equal(v.dim[1], 178); /* Rows */
  assert_int_equal(v.dim[2], 142);
  assert_int_equal(v.dim[3], 1);
  /* every file's IPP must be the corner (0, 0, k) of some slice, IOP/PixelSpacing the i, j columns */
  char **files;
  int n = list_dir(in[0], &files);
  assert_int_equal(n, 142);
  int seen[142] = {0};
  for (int f = 0; f < n; f++) {
    struct dcm_file h;
    assert_int_equal(dcm_read_file(files[f], DCM_READ_HEADER, &h, err, sizeof err), 0);
    if (f == 0)
      for (int c = 0; c < 3; c++) {
        assert_float_equal(v.ijk_to_lps[c][0], h.iop[c] * h.pixel_spacing[1], 1e-5); /* IOP normalised */
        assert_float_equal(v.ijk_to_lps[c][1], h.iop[3 + c] * h.pixel_spacing[0], 1e-5);
      }
    int hit = -1;
    for (int k = 0; k < v.dim[2] && hit < 0; k++) {
      double ijk[3] = {0, 0, k}, p[3];
      vol_mat_apply(v.ijk_to_lps, ijk, p);
      if (fabs(p[0] - h.ipp[0]) < 1e-3 && fabs(p[1] - h.ipp[1]) < 1e-3 && fabs(p[2] - h.ipp[2]) < 1e-3) hit = k;
    }
    assert_true(hit >= 0);
    seen[hit]++;
    dcm_file_free(&h);
  }
  for (int k = 0; k < 142; k++) assert_int_equal(seen[k], 1);
  free_list(files, n);
  vol_free(&v);
}

static void test_input_order_irrelevant(void **state)
{
  (void)state;
  struct volume a, b;
  char err[512];
  char **files;
  int n = list_dir(tp_test_data("phantom/group2_n9_rf0/dicom"), &files);
  /* a fixed shuffle */
  uint32_t x = 2024;
  for (int i = n - 1; i > 0; i--) {
    x = x * 1664525u + 1013904223u;
    int j = (int)(x % (uint32_t)(i + 1));
    char *t = files[i];
    files[i] = files[j];
    files[j] = t;
  }
  assert_int_equal(series_load_volume((const char *const *)files, n, &a, err, sizeof err), 0);
  qsort(files, (size_t)n, sizeof *files, cmp_str);
  assert_int_equal(series_load_volume((const char *const *)files, n, &b, err, sizeof err), 0);
  assert_memory_equal(a.dim, b.dim, sizeof a.dim);
  assert_memory_equal(a.ijk_to_lps, b.ijk_to_lps, sizeof a.ijk_to_lps);
  assert_memory_equal(a.data, b.data, vol_nvox3(a.dim) * sizeof(float));
  /* 12-bit phantom values: integral, within 0..4095 */
  for (size_t i = 0; i < vol_nvox3(a.dim); i++) assert_true(a.data[i] >= 0 && a.data[i] <= 4095 && a.data[i] == rintf(a.data[i]));
  free_list(files, n);
  vol_free(&a);
  vol_free(&b);
}

static void test_gap_refused_or_resampled(void **state)
{
  (void)state;
  struct volume full, gap;
  struct series_opts o;
  struct series_report rep;
  char err[512];
  char **files;
  int n = list_dir(tp_test_data("mr-brain/dicom"), &files);
  qsort(files, (size_t)n, sizeof *files, cmp_str);
  assert_int_equal(series_load_volume((const char *const *)files, n, &full, err, sizeof err), 0);
  char *removed = files[60];
  files[60] = files[n - 1];
  series_opts_default(&o);
  assert_int_equal(series_load((const char *const *)files, n - 1, &o, &gap, &rep, err, sizeof err), TP_ESPACING);
  assert_non_null(strstr(err, "slice steps"));
  assert_null(gap.data);
  o.resample_spacing = 1;
  assert_int_equal(series_load((const char *const *)files, n - 1, &o, &gap, &rep, err, sizeof err), 0);
  assert_true(rep.nonuniform && rep.resampled);
  assert_int_equal(gap.dim[2], 142);
  /* identical except one slice, which is the mean of its neighbours */
  size_t plane = (size_t)full.dim[0] * full.dim[1];
  int differ = -1, ndiffer = 0;
  for (int k = 0; k < 142; k++)
    if (memcmp(full.data + plane * k, gap.data + plane * k, plane * sizeof(float))) { differ = k; ndiffer++; }
  assert_int_equal(ndiffer, 1);
  assert_true(differ > 0 && differ < 141);
  for (size_t p = 0; p < plane; p++) {
    double a = full.data[plane * (differ - 1) + p], b = full.data[plane * (differ + 1) + p];
    /* midway up to the IPPs' 1e-4 mm rounding: the weight is 0.5 within 1e-3 */
    assert_float_equal(gap.data[plane * differ + p], 0.5 * a + 0.5 * b, 1e-3 * fabs(a - b) + 1e-4);
  }
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 4; c++) assert_float_equal(gap.ijk_to_lps[r][c], full.ijk_to_lps[r][c], 1e-4);
  files[n - 1] = files[60];
  files[60] = removed;
  free_list(files, n);
  vol_free(&full);
  vol_free(&gap);
}

static void test_ge_stacks(void **state)
{
  (void)state;
  struct volume v, all;
  struct series_opts o;
  struct series_report rep;
  char err[512];
  const char *in[1] = {tp_test_data("mr-ge-table/In/GE/Exam1486_Laser794mm/02_Ax_fMRI_FF_I11.1_S15.9")};
  series_opts_default(&o);
  assert_int_equal(series_load(in, 1, &o, &v, &rep, err, sizeof err), 0);
  assert_int_equal(rep.nfiles, 50);
  assert_int_equal(rep.nstacks, 5);
  for (int t = 0; t < 5; t++) {
    assert_int_equal(rep.stacks[t].temporal, t + 1);
    assert_int_equal(rep.stacks[t].nslices, 10);
  }
  assert_int_equal(v.dim[2], 10);
  assert_int_equal(v.dim[3], 1);
  o.all_stacks = 1;
  assert_int_equal(series_load(in, 1, &o, &all, &rep, err, sizeof err), 0);
  assert_int_equal(all.dim[3], 5);
  assert_memory_equal(all.data, v.data, vol_nvox3(v.dim) * sizeof(float));
  assert_float_equal(rep.step, 3.0, 1e-4);
  assert_false(rep.tilted);
  vol_free(&v);
  vol_free(&all);
}

static void read_whole(const char *p, uint8_t **buf, size_t *n)
{
  FILE *f = fopen(p, "rb");
  assert_non_null(f);
  fseek(f, 0, SEEK_END);
  *n = (size_t)ftell(f);
  fseek(f, 0, SEEK_SET);
  *buf = malloc(*n);
  assert_int_equal(fread(*buf, 1, *n, f), *n);
  fclose(f);
}

static void test_mem_equals_file(void **state)
{
  (void)state;
  const char *names[3] = {"ct-abdomen/dicom/001.dcm", "dicom-ts/In/9.dcm", "dicom-ts/In/4.dcm"};
  for (int i = 0; i < 3; i++) {
    struct dcm_file a, b;
    uint8_t *buf;
    size_t n;
    char err[512];
    read_whole(tp_test_data(names[i]), &buf, &n);
    assert_int_equal(dcm_read_file(tp_test_data(names[i]), DCM_READ_PIXELS, &a, err, sizeof err), 0);
    assert_int_equal(dcm_read_mem(buf, n, DCM_READ_PIXELS, &b, err, sizeof err), 0);
    assert_int_equal(a.rows, b.rows);
    assert_int_equal(a.cols, b.cols);
    assert_non_null(a.pixels);
    assert_memory_equal(a.pixels, b.pixels, (size_t)a.rows * a.cols * a.frames * sizeof(int32_t));
    assert_memory_equal(a.ipp, b.ipp, sizeof a.ipp);
    if (i == 0) {
      assert_string_equal(a.tsuid, "1.2.840.10008.1.2.4.90");
      assert_int_equal(a.bits_stored, 12);
      assert_true(a.has_rescale && a.intercept == -1024);
    } else {
      assert_int_equal(a.mosaic_slices, 35);
      assert_true(a.has_csa_normal);
    }
    /* every prefix of a small file is refused cleanly (never a crash, never success with pixels) */
    if (i == 2)
      for (size_t cut = 0; cut < n; cut += n / 97 + 1) {
        struct dcm_file c;
        int rc = dcm_read_mem(buf, cut, DCM_READ_PIXELS, &c, err, sizeof err);
        assert_true(rc < 0);
        assert_null(c.pixels);
        dcm_file_free(&c);
      }
    dcm_file_free(&a);
    dcm_file_free(&b);
    free(buf);
  }
}

static void test_refusals(void **state)
{
  (void)state;
  struct volume v;
  char err[512];
  const char *missing[1] = {tp_test_data("no/such/dir")};
  assert_int_equal(series_load_volume(missing, 1, &v, err, sizeof err), TP_ENOENT);
  const char *rows[1] = {tp_test_data("mr-brain/bad-input/rows-mismatch.dcm")};
  assert_int_equal(series_load_volume(rows, 1, &v, err, sizeof err), TP_EPIXEL);
  assert_non_null(strstr(err, "Rows 356"));
  assert_null(v.data);
  const char *mixed[2] = {tp_test_data("dicom-ts/In/1.dcm"), tp_test_data("ct-abdomen/dicom/001.dcm")};
  assert_int_equal(series_load_volume(mixed, 2, &v, err, sizeof err), TP_ESERIES);
  const char *empty_uids[1] = {tp_test_data("ct-abdomen/bad-input")};
  /* several files with empty UIDs and a traversal UID: not one series */
  assert_int_equal(series_load_volume(empty_uids, 1, &v, err, sizeof err), TP_ESERIES);
  assert_int_equal(series_load_volume(NULL, 0, &v, err, sizeof err), TP_EINVAL);
  char tmpl[64];
  assert_int_equal(tp_test_mkdtemp(tmpl, sizeof tmpl, "series-empty"), 0);
  const char *empty[1] = {tmpl};
  assert_int_equal(series_load_volume(empty, 1, &v, err, sizeof err), TP_ENOENT);
  rmdir(tmpl);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_brain_geometry),   cmocka_unit_test(test_input_order_irrelevant),
    cmocka_unit_test(test_gap_refused_or_resampled), cmocka_unit_test(test_ge_stacks),
    cmocka_unit_test(test_mem_equals_file),  cmocka_unit_test(test_refusals),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
