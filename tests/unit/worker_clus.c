/* Unit tests of worker/seg/clus.c with known answers: K-means, FCM and KFCM find the centres of
 * a three-class mixture and label it as the truth; one class and an empty domain are refused. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "clus.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

static void clustering(void **st)
{
  (void)st;
  struct volume v;
  struct mask t;
  tp_test_three_class(&v, &t);
  enum clus_method ms[3] = {CLUS_KMEANS, CLUS_FCM, CLUS_KFCM};
  for (int q = 0; q < 3; q++) {
    struct clus_params p;
    clus_params_default(&p);
    p.method = ms[q];
    struct mask out;
    struct clus_result r;
    assert_int_equal(clus_segment(&v, NULL, &p, &out, &r, NULL, 0), 0);
    assert_true(fabs(r.centre[0] - 50) < 1.5 && fabs(r.centre[1] - 120) < 1.5 && fabs(r.centre[2] - 180) < 1.5);
    size_t ok = 0;
    for (size_t i = 0; i < vol_nvox3(v.dim); i++) ok += out.data[i] == t.data[i];
    assert_true(ok > 0.999 * vol_nvox3(v.dim));
    mask_free(&out);
  }
  struct clus_params p;
  clus_params_default(&p);
  p.k = 1;
  struct mask out;
  assert_int_equal(clus_segment(&v, NULL, &p, &out, NULL, NULL, 0), TP_EINVAL);
  /* an empty domain is refused */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  clus_params_default(&p);
  assert_int_equal(clus_segment(&v, &dom, &p, &out, NULL, NULL, 0), TP_EEMPTY);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(clustering)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
