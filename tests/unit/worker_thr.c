/* Unit tests of worker/seg/thr.c with known answers: Otsu's and Kapur's thresholds on a
 * three-class mixture, Otsu's two-class cut in the empty gap of a bimodal histogram, and Kapur's
 * maximum entropy splitting a uniform histogram into equal parts. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "thr.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

static void thresholds(void **st)
{
  (void)st;
  struct volume v;
  struct mask t;
  tp_test_three_class(&v, &t);
  double th[2];
  assert_int_equal(thr_find(&v, NULL, THR_OTSU, 3, th, NULL), 0);
  assert_true(th[0] > 70 && th[0] < 100 && th[1] > 135 && th[1] < 165);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 3, th, NULL), 0);
  print_message("kapur %.1f %.1f\n", th[0], th[1]);
  assert_true(th[0] > 50 && th[0] < 120 && th[1] > 120 && th[1] < 180);
  /* two classes: the cut falls in the gap of a bimodal histogram */
  struct mask dom;
  assert_int_equal(mask_alloc(&dom, t.dim), 0);
  for (size_t i = 0; i < vol_nvox3(t.dim); i++) dom.data[i] = t.data[i] != 2;
  {
    struct mask o2;
    assert_int_equal(thr_segment(&v, &dom, THR_OTSU, 2, &o2, th, NULL), 0);
    for (size_t i = 0; i < vol_nvox3(t.dim); i++) /* Otsu's cut falls in the empty gap */
      assert_int_equal(o2.data[i], t.data[i] == 1 ? 1 : t.data[i] == 3 ? 2 : 0);
    mask_free(&o2);
  }
  /* a uniform histogram: Kapur's maximum entropy splits it into equal parts */
  for (size_t i = 0; i < vol_nvox3(v.dim); i++) v.data[i] = (float)(i % 256);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 2, th, NULL), 0);
  assert_true(fabs(th[0] - 127.5) < 2);
  assert_int_equal(thr_find(&v, NULL, THR_KAPUR, 3, th, NULL), 0);
  assert_true(fabs(th[0] - 85) < 2 && fabs(th[1] - 170) < 2);
  mask_free(&dom);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(thresholds)
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
