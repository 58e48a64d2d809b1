/* Unit tests of ct-organ's seed retry (worker/seg/seg.c, profile_ct_organ and settle_seed) on a
 * small made-up CT: a bright organ (150 HU) in soft tissue whose density drifts (40 HU with a
 * slope, so that its seed balls are less uniform than the organ's), air around the body, and a
 * thin dark band of fat (-100 HU). A seed clicked on the band starts from a ball that spans fat,
 * organ and soft tissue: its band floods the body and the seed is moved once, into the organ
 * (the most uniform ball within 6 mm). The retry's region must close around the seed clicked:
 *   - band_inside_the_organ_is_retried: the band is a disc inside the organ, the organ lies on
 *     both sides of the click, the retry's region surrounds it and is returned;
 *   - band_beside_the_organ_is_refused: the band lies along the organ's face, the organ on one
 *     side of the click only; the region grown from the moved seed does not reach around the
 *     point clicked (it is the structure beside it) and the result is refused with TP_ESEG and
 *     the reason. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "seg.h"
#include "tp_err.h"
#include "vol.h"

#define NX 64
#define ORG_LO 16 /* the organ: the cube [ORG_LO, ORG_HI) on every axis */
#define ORG_HI 48

static float *at(struct volume *v, int x, int y, int z) { return &v->data[((size_t)z * NX + y) * NX + x]; }

/* the phantom without its band: 1 mm voxels, identity geometry (LPS mm = voxel index) */
static void phantom(struct volume *v)
{
  int dim[4] = {NX, NX, NX, 1};
  assert_int_equal(vol_alloc(v, dim), 0);
  for (int z = 0; z < NX; z++)
    for (int y = 0; y < NX; y++)
      for (int x = 0; x < NX; x++) {
        int body = x >= 3 && y >= 3 && z >= 3 && x < NX - 3 && y < NX - 3 && z < NX - 3;
        int organ = x >= ORG_LO && y >= ORG_LO && z >= ORG_LO && x < ORG_HI && y < ORG_HI && z < ORG_HI;
        *at(v, x, y, z) = !body ? -1000.0f : organ ? 150.0f : (float)(40.0 + 1.5 * (y - NX / 2));
      }
}

static int run(const struct volume *v, const double seed[3], struct mask *out, struct seg_report *rep, char *err,
               size_t errlen)
{
  struct seg_opts o;
  seg_opts_default(&o);
  o.profile = SEG_CT_ORGAN;
  o.has_seed = 1;
  memcpy(o.seed_lps, seed, sizeof o.seed_lps);
  memset(rep, 0, sizeof *rep);
  return seg_run(v, &o, out, rep, err, errlen);
}

static void band_inside_the_organ_is_retried(void **st)
{
  (void)st;
  struct volume v;
  phantom(&v);
  /* a disc of fat, 2 voxels thick and 3 mm in radius, across the organ's middle */
  for (int z = 31; z <= 32; z++)
    for (int y = 0; y < NX; y++)
      for (int x = 0; x < NX; x++)
        if ((x - 32) * (x - 32) + (y - 32) * (y - 32) <= 9) *at(&v, x, y, z) = -100.0f;
  double seed[3] = {32, 32, 32};
  struct mask out = {0};
  struct seg_report rep;
  char err[512] = "";
  int rc = run(&v, seed, &out, &rep, err, sizeof err);
  print_message("inside: rc %d, moved %.2f mm (%s)\n", rc, rep.seed_moved_mm, rep.seed_retry);
  assert_int_equal(rc, 0);
  assert_true(rep.seed_moved_mm > 0); /* the first growth failed and the seed was moved */
  assert_non_null(strstr(rep.seed_retry, "flooded"));
  /* the organ on both sides of the disc, and nothing outside the organ (its face's two voxel
   * layers, blurred by the local-mean box with the soft tissue, stay out) */
  long long in = 0, outside = 0;
  for (int z = 0; z < NX; z++)
    for (int y = 0; y < NX; y++)
      for (int x = 0; x < NX; x++) {
        int organ = x >= ORG_LO && y >= ORG_LO && z >= ORG_LO && x < ORG_HI && y < ORG_HI && z < ORG_HI;
        uint8_t m = out.data[((size_t)z * NX + y) * NX + x];
        in += organ && m;
        outside += !organ && m;
      }
  print_message("inside: %lld voxels in the organ, %lld outside\n", in, outside);
  int side = ORG_HI - ORG_LO - 4;
  assert_true(in >= (long long)side * side * side * 9 / 10);
  assert_int_equal(outside, 0);
  assert_int_equal(out.data[((size_t)26 * NX + 32) * NX + 32], 1);
  assert_int_equal(out.data[((size_t)38 * NX + 32) * NX + 32], 1);
  mask_free(&out);
  vol_free(&v);
}

static void band_beside_the_organ_is_refused(void **st)
{
  (void)st;
  struct volume v;
  phantom(&v);
  /* a slab of fat, 3 voxels thick, along the organ's face x = ORG_LO and wider than it */
  for (int z = ORG_LO - 6; z < ORG_HI + 6; z++)
    for (int y = ORG_LO - 6; y < ORG_HI + 6; y++)
      for (int x = ORG_LO - 3; x < ORG_LO; x++) *at(&v, x, y, z) = -100.0f;
  double seed[3] = {ORG_LO - 2, 32, 32};
  struct mask out = {0};
  struct seg_report rep;
  char err[512] = "";
  int rc = run(&v, seed, &out, &rep, err, sizeof err);
  print_message("beside: rc %d moved %.2f mm (%s): %s\n", rc, rep.seed_moved_mm, rep.seed_retry, err);
  assert_int_equal(rc, TP_ESEG);
  assert_true(rep.seed_moved_mm > 0);
  assert_non_null(strstr(rep.seed_retry, "flooded"));
  assert_non_null(strstr(err, "does not close around it"));
  mask_free(&out);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(band_inside_the_organ_is_retried),
    cmocka_unit_test(band_beside_the_organ_is_refused),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
