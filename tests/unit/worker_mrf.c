/* Unit tests of worker/seg/mrf.c: under strong noise the Potts-MRF misclassifies fewer voxels than
 * K-means (the point of its prior); under a multiplicative bias field it beats K-means too, and
 * by its field (the same model without the field does worse); the result is the same twice and
 * with another thread count; a domain is honoured; bad parameters and an empty domain are
 * refused; the peak memory is the model's arrays (posteriors, field) and one label byte a voxel. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "clus.h"
#include "mrf.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

static size_t kmeans_wrong(const struct volume *v, const struct mask *t)
{
  struct clus_params cp;
  clus_params_default(&cp);
  struct mask k;
  assert_int_equal(clus_segment(v, NULL, &cp, &k, NULL, NULL, 0), 0);
  size_t e = tp_test_wrong(&k, t);
  mask_free(&k);
  return e;
}

static void mrf_beats_kmeans_under_noise(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, m;
  /* the three slabs (means 50, 120, 180) with noise sd 30: neighbouring classes overlap */
  tp_test_three_class_sd(&v, &t, 30, 7);
  struct mrf_params p;
  mrf_params_default(&p);
  struct mrf_result r;
  assert_int_equal(mrf_segment(&v, NULL, &p, &m, &r, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), ek = kmeans_wrong(&v, &t), em = tp_test_wrong(&m, &t);
  print_message("misclassified: kmeans %zu (%.1f %%), mrf %zu (%.1f %%), %d iterations, converged %d\n", ek,
                100.0 * ek / N, em, 100.0 * em / N, r.iterations, r.converged);
  assert_true(ek > 0.10 * N); /* the noise is strong enough to matter for K-means */
  assert_true(em < 0.2 * ek); /* the prior removes most of it */
  assert_true(r.centre[0] < r.centre[1] && r.centre[1] < r.centre[2]);
  for (int c = 0; c < 3; c++) assert_true(fabs(r.centre[c] - (c == 0 ? 50 : c == 1 ? 120 : 180)) < 8);
  assert_true(fabs(r.sd[1] - 30) < 6); /* the pooled s.d. is the noise's */
  assert_true(r.iterations >= 1 && r.iterations <= p.max_iter);
  mask_free(&m);
  mask_free(&t);
  vol_free(&v);
}

static void mrf_corrects_a_bias_field(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, m, m0;
  tp_test_three_class_sd(&v, &t, 8, 11);
  /* a multiplicative field 0.7..1.3 along y, across the slabs: at its dark end the bright class
   * (180 * 0.7 = 126) lies on the middle class's mean, so no global threshold is right */
  for (size_t i = 0; i < vol_nvox3(v.dim); i++) {
    int y = (int)(i / 40 % 40);
    v.data[i] *= (float)(0.7 + 0.6 * y / 39.0);
  }
  struct mrf_params p;
  mrf_params_default(&p);
  struct mrf_result r;
  assert_int_equal(mrf_segment(&v, NULL, &p, &m, &r, NULL, 0), 0);
  p.bias_fwhm_mm = 0;
  struct mrf_result r0;
  assert_int_equal(mrf_segment(&v, NULL, &p, &m0, &r0, NULL, 0), 0);
  size_t N = vol_nvox3(v.dim), ek = kmeans_wrong(&v, &t), em = tp_test_wrong(&m, &t), e0 = tp_test_wrong(&m0, &t);
  print_message("misclassified: kmeans %zu (%.1f %%), mrf without field %zu (%.1f %%), mrf %zu (%.1f %%); "
                "field %.3f..%.3f, %d iterations\n", ek, 100.0 * ek / N, e0, 100.0 * e0 / N, em, 100.0 * em / N,
                r.bias_min, r.bias_max, r.iterations);
  assert_true(ek > 0.10 * N);
  assert_true(em < 0.25 * ek);
  assert_true(em < 0.5 * e0);              /* the field, not only the prior, does it */
  assert_true(r.bias_max / r.bias_min > 1.4); /* the true field spans 1.3 / 0.7 = 1.86 */
  assert_true(r0.bias_min == 1 && r0.bias_max == 1);
  mask_free(&m);
  mask_free(&m0);
  mask_free(&t);
  vol_free(&v);
}

static void mrf_is_deterministic(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b, c;
  tp_test_three_class_sd(&v, &t, 30, 7);
  for (size_t i = 0; i < vol_nvox3(v.dim); i++) v.data[i] *= (float)(0.8 + 0.4 * (i / 1600) / 29.0);
  struct mrf_params p;
  mrf_params_default(&p);
  p.nthreads = 1;
  assert_int_equal(mrf_segment(&v, NULL, &p, &a, NULL, NULL, 0), 0);
  assert_int_equal(mrf_segment(&v, NULL, &p, &b, NULL, NULL, 0), 0);
  p.nthreads = 3;
  assert_int_equal(mrf_segment(&v, NULL, &p, &c, NULL, NULL, 0), 0);
  assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
  assert_memory_equal(a.data, c.data, vol_nvox3(v.dim));
  mask_free(&a);
  mask_free(&b);
  mask_free(&c);
  /* a domain: outside it the labels are 0, inside 1..k */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) dom.data[i] = (i / 40) % 40 < 20;
  assert_int_equal(mrf_segment(&v, &dom, &p, &a, NULL, NULL, 0), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++)
    assert_true(dom.data[i] ? a.data[i] >= 1 && a.data[i] <= 3 : a.data[i] == 0);
  mask_free(&a);
  /* refusals */
  char err[128];
  p.k = 1;
  assert_int_equal(mrf_segment(&v, NULL, &p, &a, NULL, err, sizeof err), TP_EINVAL);
  mrf_params_default(&p);
  p.beta = -1;
  assert_int_equal(mrf_segment(&v, NULL, &p, &a, NULL, err, sizeof err), TP_EINVAL);
  mrf_params_default(&p);
  p.max_iter = 0;
  assert_int_equal(mrf_segment(&v, NULL, &p, &a, NULL, err, sizeof err), TP_EINVAL);
  mrf_params_default(&p);
  p.bias_fwhm_mm = NAN;
  assert_int_equal(mrf_segment(&v, NULL, &p, &a, NULL, err, sizeof err), TP_EINVAL);
  mrf_params_default(&p);
  memset(dom.data, 0, vol_nvox3(t.dim));
  assert_int_equal(mrf_segment(&v, &dom, &p, &a, NULL, err, sizeof err), TP_EEMPTY);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

static long maxrss_kb(void)
{
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss;
}

/* mr-brain's peak memory is this stage's (issue 4's bar: 8x the float input): in a child process,
 * the rise of the peak RSS over an image and a domain already in memory must stay within the
 * posteriors (k floats a voxel), the field (one float) and one label byte, i.e. no second
 * byte-per-voxel copy of the domain, the K-means start or the output beside them */
static void mrf_peak_memory(void **st)
{
  (void)st;
  pid_t pid = fork();
  assert_true(pid >= 0);
  if (pid == 0) {
    int dim[4] = {160, 160, 160, 1};
    struct volume v;
    struct mask dom, m;
    if (vol_alloc(&v, dim) || mask_alloc(&dom, dim)) _exit(2);
    size_t N = vol_nvox3(dim);
    uint64_t rs = 5;
    for (size_t i = 0; i < N; i++) {
      int x = (int)(i % 160);
      v.data[i] = (float)((x < 50 ? 50 : x < 100 ? 120 : 180) + 20 * tp_test_nrand(&rs));
      dom.data[i] = x > 2 && x < 157;
    }
    struct mrf_params p;
    mrf_params_default(&p);
    p.max_iter = 3;
    struct mrf_result r;
    long before = maxrss_kb();
    if (mrf_segment(&v, &dom, &p, &m, &r, NULL, 0)) _exit(3);
    long rise = maxrss_kb() - before;
    /* the model: k + 1 floats and a label byte a voxel, two floats a block of the field's grid */
    double blocks = (double)r.bias_grid[0] * r.bias_grid[1] * r.bias_grid[2];
    double model = (4.0 * p.k + 4 + 1) * (double)N + 8 * blocks, slack = 0.5 * (double)N;
    fprintf(stderr, "mrf peak RSS rise %ld KB = %.2f bytes a voxel (the model's arrays: %.2f)\n", rise,
            rise * 1024.0 / (double)N, model / (double)N);
    _exit(rise * 1024.0 <= model + slack ? 0 : 1);
  }
  int status = 0;
  assert_int_equal(waitpid(pid, &status, 0), pid);
  assert_true(WIFEXITED(status));
  assert_int_equal(WEXITSTATUS(status), 0);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(mrf_beats_kmeans_under_noise),
    cmocka_unit_test(mrf_corrects_a_bias_field),
    cmocka_unit_test(mrf_is_deterministic),
    cmocka_unit_test(mrf_peak_memory),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
