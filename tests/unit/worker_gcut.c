/* Unit tests of worker/seg/gcut.c: the Boykov-Kolmogorov max-flow equals the minimum cut found by
 * trying all 2^n cuts of tiny random grid graphs (6 and 26 neighbours, random directed
 * capacities, many seeds), and the side it returns is such a cut; the seeded graph cut recovers a
 * noisy ball beside a brighter one (Dice > 0.9), the same twice; the star prior about
 * several centres takes a C-shaped organ's arms that the star about the seed alone cannot; a seed
 * outside the grid, a bad neighbourhood, a zero centre gap and a node on the grid's face are
 * refused. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "gcut.h"
#include "tp_err.h"
#include "tp_test_vol.h"
#include "vol.h"

/* The cost of the cut "in[v] = source side" of g (t-links and arcs from the source side out). */
static long long cut_cost(const struct gcut_graph *g, const int32_t *cap, const int32_t *cs,
                          const int32_t *ct, const uint8_t *in)
{
  const int K = g->nbh, n0 = g->dim[0], n1 = g->dim[1];
  size_t M = vol_nvox3(g->dim);
  long long c = 0;
  for (size_t v = 0; v < M; v++) {
    c += in[v] ? ct[v] : cs[v];
    if (!in[v]) continue;
    for (int k = 0; k < K; k++) {
      if (!cap[v * K + k]) continue;
      int d[3];
      gcut_dir(K, k, d);
      size_t u = v + d[0] + (ptrdiff_t)d[1] * n0 + (ptrdiff_t)d[2] * n0 * n1;
      if (!in[u]) c += cap[v * K + k];
    }
  }
  return c;
}

/* Random capacities on the interior of a grid of interior size a x b x c (framed by a layer of
 * non-nodes): each arc and t-link zero with probability 0.3, else 1..hi. */
static void random_graph(struct gcut_graph *g, int nbh, const int in[3], uint64_t *rs, int hi)
{
  g->nbh = nbh;
  for (int a = 0; a < 3; a++) g->dim[a] = in[a] + 2;
  size_t M = vol_nvox3(g->dim);
  g->cap = calloc(M * nbh, sizeof(int32_t));
  g->cs = calloc(M, sizeof(int32_t));
  g->ct = calloc(M, sizeof(int32_t));
  assert_non_null(g->cap);
  assert_non_null(g->cs);
  assert_non_null(g->ct);
  const int n0 = g->dim[0], n1 = g->dim[1], n2 = g->dim[2];
#define RCAP() (tp_test_urand(rs) < 0.3 ? 0 : 1 + (int32_t)(tp_test_urand(rs) * hi))
  for (int z = 1; z < n2 - 1; z++)
    for (int y = 1; y < n1 - 1; y++)
      for (int x = 1; x < n0 - 1; x++) {
        size_t v = ((size_t)z * n1 + y) * n0 + x;
        g->cs[v] = RCAP();
        g->ct[v] = RCAP();
        for (int k = 0; k < nbh; k++) {
          int d[3];
          gcut_dir(nbh, k, d);
          int qx = x + d[0], qy = y + d[1], qz = z + d[2];
          if (qx < 1 || qy < 1 || qz < 1 || qx > n0 - 2 || qy > n1 - 2 || qz > n2 - 2) continue;
          g->cap[v * nbh + k] = RCAP();
        }
      }
#undef RCAP
}

/* All 2^n assignments of the n interior nodes: the minimum cut's cost (over a list of the arcs
 * between interior nodes, so that 2^14 cuts of 26-neighbour graphs stay quick). */
static long long brute_min_cut(const struct gcut_graph *g)
{
  const int K = g->nbh, n0 = g->dim[0], n1 = g->dim[1], n2 = g->dim[2];
  size_t M = vol_nvox3(g->dim);
  int n = 0, na = 0, *pos = malloc(sizeof(int) * M);
  size_t idx[32];
  int au[32 * 26], av[32 * 26];
  long long ac[32 * 26];
  assert_non_null(pos);
  for (size_t v = 0; v < M; v++) {
    int x = (int)(v % n0), y = (int)(v / n0 % n1), z = (int)(v / ((size_t)n0 * n1));
    pos[v] = -1;
    if (x && y && z && x < n0 - 1 && y < n1 - 1 && z < n2 - 1) pos[v] = n, idx[n++] = v;
  }
  for (int i = 0; i < n; i++)
    for (int k = 0; k < K; k++) {
      if (!g->cap[idx[i] * K + k]) continue;
      int d[3];
      gcut_dir(K, k, d);
      size_t u = idx[i] + d[0] + (ptrdiff_t)d[1] * n0 + (ptrdiff_t)d[2] * n0 * n1;
      assert_true(pos[u] >= 0);
      au[na] = i, av[na] = pos[u], ac[na++] = g->cap[idx[i] * K + k];
    }
  long long best = -1;
  for (uint32_t s = 0; s < (1u << n); s++) {
    long long c = 0;
    for (int i = 0; i < n; i++) c += s >> i & 1 ? g->ct[idx[i]] : g->cs[idx[i]];
    for (int e = 0; e < na; e++) c += (s >> au[e] & 1) && !(s >> av[e] & 1) ? ac[e] : 0;
    if (best < 0 || c < best) best = c;
  }
  free(pos);
  return best;
}

static void maxflow_equals_brute_force_min_cut(void **st)
{
  (void)st;
  /* interior sizes up to 14 nodes: 2^14 cuts each */
  const int sizes[][3] = {{1, 1, 1}, {2, 1, 1}, {3, 2, 1}, {2, 2, 2}, {4, 3, 1}, {3, 2, 2}, {7, 2, 1}, {2, 7, 1}, {1, 2, 7}};
  const int nsz = (int)(sizeof sizes / sizeof sizes[0]);
  int runs = 0, nontrivial = 0;
  for (int nbh = 6; nbh <= 26; nbh += 20)
    for (uint64_t seed = 1; seed <= 60; seed++)
      for (int si = 0; si < nsz; si++) {
        uint64_t rs = seed * 7919 + (uint64_t)si * 104729 + (uint64_t)nbh;
        struct gcut_graph g;
        random_graph(&g, nbh, sizes[si], &rs, seed % 3 == 0 ? 3 : 50);
        size_t M = vol_nvox3(g.dim);
        int32_t *cap0 = malloc(sizeof(int32_t) * M * nbh), *cs0 = malloc(sizeof(int32_t) * M),
                *ct0 = malloc(sizeof(int32_t) * M);
        uint8_t *side = malloc(M);
        assert_true(cap0 && cs0 && ct0 && side);
        memcpy(cap0, g.cap, sizeof(int32_t) * M * nbh);
        memcpy(cs0, g.cs, sizeof(int32_t) * M);
        memcpy(ct0, g.ct, sizeof(int32_t) * M);
        long long want = brute_min_cut(&g), flow = -1;
        assert_int_equal(gcut_maxflow(&g, side, &flow, NULL, NULL, 0), 0);
        if (flow != want)
          print_message("nbh %d seed %llu size %dx%dx%d: flow %lld, minimum cut %lld\n", nbh, (unsigned long long)seed,
                        sizes[si][0], sizes[si][1], sizes[si][2], flow, want);
        assert_int_equal(flow, want);
        /* the side returned is a minimum cut of the original capacities */
        assert_int_equal(cut_cost(&g, cap0, cs0, ct0, side), want);
        /* the residuals are a flow's: nothing is left negative */
        for (size_t i = 0; i < M * nbh; i++) assert_true(g.cap[i] >= 0);
        int some = 0;
        for (size_t v = 0; v < M; v++) some |= side[v];
        nontrivial += some && want > 0;
        runs++;
        free(cap0);
        free(cs0);
        free(ct0);
        free(side);
        free(g.cap);
        free(g.cs);
        free(g.ct);
      }
  print_message("%d random graphs, %d with a non-empty source side and a positive cut\n", runs, nontrivial);
  assert_true(nontrivial > runs / 4);
}

static void face_node_refused(void **st)
{
  (void)st;
  struct gcut_graph g;
  uint64_t rs = 5;
  int in[3] = {2, 2, 2};
  random_graph(&g, 6, in, &rs, 10);
  uint8_t side[64];
  long long flow;
  g.cs[0] = 1; /* voxel (0, 0, 0): on a face */
  assert_int_equal(gcut_maxflow(&g, side, &flow, NULL, NULL, 0), TP_EINVAL);
  g.cs[0] = 0;
  g.cap[(((size_t)1 * 4 + 1) * 4 + 1) * 6 + 0] = 3; /* (1,1,1) -> (1,1,0), into a face voxel */
  assert_int_equal(gcut_maxflow(&g, side, &flow, NULL, NULL, 0), TP_EINVAL);
  free(g.cap);
  free(g.cs);
  free(g.ct);
}

/* The ball from its seed under the two ways of taking the organ's s.d.: unsmoothed (sigma_mm 0)
 * with the default raw_sd, and smoothed with raw_sd 0 and a wider band. (The defaults together,
 * smoothing and the unsmoothed s.d., fit CT's texture, not this white noise: the band then holds
 * the smoothed rim, the re-estimated mean follows it outwards and the cut takes the background.) */
static void ball_from_seed(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b;
  tp_test_noisy_ball(&v, &t);
  int seed[3] = {20, 24, 24};
  for (int variant = 0; variant < 2; variant++)
    for (int nbh = 6; nbh <= 26; nbh += 20) {
      struct gcut_params p;
      gcut_params_default(&p);
      p.nbh = nbh;
      if (variant == 0) {
        p.sigma_mm = 0;
      } else {
        p.raw_sd = 0;
        p.band_k = 4;
      }
      struct gcut_stats s;
      assert_int_equal(gcut_segment(&v, seed, &p, &a, &s, NULL, 0), 0);
      double d = tp_test_dice(&a, &t);
      print_message("%s, nbh %d: dice %.4f, flow %.1f, %lld nodes, %d cuts, %lld augmentations, %.2f + %.2f s, %.1f MB\n",
                    variant ? "smoothed, raw_sd 0, band 4 sd" : "unsmoothed", nbh, d, s.flow, s.nodes, s.iterations,
                    s.augmentations, s.seconds_build, s.seconds_flow, s.graph_bytes / 1e6);
      assert_true(d > 0.9);
      assert_true(s.source_seeds > 0 && s.sink_seeds > 0 && s.nodes > 0 && s.flow > 0);
      assert_int_equal(gcut_segment(&v, seed, &p, &b, NULL, NULL, 0), 0);
      assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
      mask_free(&a);
      mask_free(&b);
    }
  struct gcut_params p;
  gcut_params_default(&p);
  int out[3] = {20, 48, 24};
  assert_int_equal(gcut_segment(&v, out, &p, &a, NULL, NULL, 0), TP_ESEED);
  p.nbh = 8;
  assert_int_equal(gcut_segment(&v, seed, &p, &a, NULL, NULL, 0), TP_EINVAL);
  mask_free(&t);
  vol_free(&v);
}

/* The concave organ of tp_test_c_shape from a seed in the C's bar: the star about the seed alone
 * (Veksler's) cannot take the arms' far halves, whose lines to the seed cross the gap between the
 * arms; the star about several centres taken inside that first cut (GCUT_STAR_MULTI) takes them,
 * each voxel's line running to a centre in its own arm. */
static void multi_star_follows_a_concave_organ(void **st)
{
  (void)st;
  struct volume v;
  struct mask t, a, b;
  tp_test_c_shape(&v, &t);
  int seed[3] = {12, 32, 12};
  for (int nbh = 6; nbh <= 26; nbh += 20) {
    double d[3] = {0};
    for (int star = GCUT_STAR_LINE; star <= GCUT_STAR_MULTI; star++) {
      struct gcut_params p;
      gcut_params_default(&p);
      p.sigma_mm = 0; /* white noise: see ball_from_seed */
      p.star = star;
      p.nbh = nbh;
      struct gcut_stats s;
      assert_int_equal(gcut_segment(&v, seed, &p, &a, &s, NULL, 0), 0);
      /* the arms' far halves */
      size_t tip = 0, tip_got = 0;
      for (size_t i = 0; i < vol_nvox3(v.dim); i++)
        if (t.data[i] && (int)(i % 64) > 36) tip++, tip_got += a.data[i] != 0;
      d[star] = tp_test_dice(&a, &t);
      print_message("%s, nbh %d: dice %.4f, far halves %zu of %zu, %d centres, %d cuts\n",
                    star == GCUT_STAR_MULTI ? "centres" : "seed only", nbh, d[star], tip_got, tip, s.centres, s.iterations);
      if (star == GCUT_STAR_LINE) {
        assert_int_equal(s.centres, 1);
        assert_true(tip_got < tip / 2);
      } else {
        assert_true(s.centres > 1);
        assert_true(tip_got > tip * 95 / 100);
        assert_true(d[star] > 0.95 && d[star] > d[GCUT_STAR_LINE] + 0.1);
        assert_int_equal(gcut_segment(&v, seed, &p, &b, NULL, NULL, 0), 0); /* deterministic */
        assert_memory_equal(a.data, b.data, vol_nvox3(v.dim));
        mask_free(&b);
      }
      mask_free(&a);
    }
  }
  struct gcut_params p;
  gcut_params_default(&p);
  p.centre_gap_mm = 0;
  assert_int_equal(gcut_segment(&v, seed, &p, &a, NULL, NULL, 0), TP_EINVAL);
  mask_free(&t);
  vol_free(&v);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(maxflow_equals_brute_force_min_cut),
    cmocka_unit_test(face_node_refused),
    cmocka_unit_test(ball_from_seed),
    cmocka_unit_test(multi_star_follows_a_concave_organ),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
