/* Unit tests of the query side of the REST API: api_studies.c's translation of DICOM matching
 * (PS3.4 C.2.2.2.4 wildcards into GLOB and LIKE patterns with their own special characters
 * escaped; date ranges; strict integers), api_series.c's geometry (spacing along the normal,
 * unknown geometry and why), and idx_sqlite.c's read-only queries on a real index in a temporary
 * directory: the study list with every filter (a literal "%", "_" and "[" in a value match only
 * themselves), paging and its total, a study, its series, a series' instances in InstanceNumber
 * order with pixel spacing and orientation as indexed, one instance, unknown UIDs, and many
 * threads querying at once (each must get its own connection's answers, complete); the index's
 * generation (the study list cache's tag) moving with each write and distinct between opens. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "api_series.h"
#include "api_studies.h"
#include "idx.h"
#include "idx_sqlite.h"
#include "tp_err.h"
#include "tp_test.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void glob_like(void **state)
{
  (void)state;
  char b[64];
  assert_int_equal(api_studies_glob("", b, sizeof b), 1);
  assert_int_equal(api_studies_glob("*", b, sizeof b), 1);
  assert_int_equal(api_studies_glob("**", b, sizeof b), 1);
  assert_int_equal(api_studies_glob("TS-CT*", b, sizeof b), 0);
  assert_string_equal(b, "TS-CT*");
  assert_int_equal(api_studies_glob("A?C", b, sizeof b), 0);
  assert_string_equal(b, "A?C");
  assert_int_equal(api_studies_glob("a[1]*", b, sizeof b), 0);
  assert_string_equal(b, "a[[]1]*");
  assert_int_equal(api_studies_glob("x%_\\", b, sizeof b), 0);
  assert_string_equal(b, "x%_\\");
  assert_int_equal(api_studies_glob("bad\nvalue", b, sizeof b), TP_EINVAL);
  assert_int_equal(api_studies_glob("0123456789", b, 8), TP_ERANGE);
  assert_int_equal(api_studies_like("", b, sizeof b), 1);
  assert_int_equal(api_studies_like("Anon^*", b, sizeof b), 0);
  assert_string_equal(b, "Anon^%");
  assert_int_equal(api_studies_like("?a%b_c\\d", b, sizeof b), 0);
  assert_string_equal(b, "_a\\%b\\_c\\\\d");
  assert_int_equal(api_studies_like("x\x7f", b, sizeof b), TP_EINVAL);
  assert_int_equal(api_studies_like("%%%%", b, 8), TP_ERANGE);
}

static void dates_and_ints(void **state)
{
  (void)state;
  char f[9], t[9];
  assert_int_equal(api_studies_dates("", f, t), 1);
  assert_int_equal(api_studies_dates("20221208", f, t), 0);
  assert_string_equal(f, "20221208");
  assert_string_equal(t, "20221208");
  assert_int_equal(api_studies_dates("20220101-20221231", f, t), 0);
  assert_string_equal(f, "20220101");
  assert_string_equal(t, "20221231");
  assert_int_equal(api_studies_dates("-20221231", f, t), 0);
  assert_string_equal(f, "");
  assert_string_equal(t, "20221231");
  assert_int_equal(api_studies_dates("20220101-", f, t), 0);
  assert_string_equal(f, "20220101");
  assert_string_equal(t, "");
  assert_int_equal(api_studies_dates("20240229", f, t), 0);   /* a leap day */
  assert_int_equal(api_studies_dates("20000229", f, t), 0);   /* 2000 is a leap year */
  const char *bad[] = {"-", "2022", "202212080", "20221301", "20221232", "20230229", "19000229", "2022-12-08",
                       "20221208-20221207", "20221208--", "x0221208", "20221208-2022", "20221208 ", "*"};
  for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++)
    assert_int_equal(api_studies_dates(bad[i], f, t), TP_EINVAL);
  long v = -1;
  assert_int_equal(api_studies_int("100", 1, 1000, &v), 0);
  assert_int_equal(v, 100);
  assert_int_equal(api_studies_int("0", 0, 10, &v), 0);
  assert_int_equal(v, 0);
  const char *badi[] = {"", "0", "1001", "-1", "+5", "1e2", "12a", " 1", "99999999999999999999"};
  for (size_t i = 0; i < sizeof badi / sizeof badi[0]; i++) assert_int_equal(api_studies_int(badi[i], 1, 1000, &v), TP_EINVAL);
}

static void geometry(void **state)
{
  (void)state;
  double x[6];
  assert_int_equal(api_series_numbers("1\\0\\0\\0\\1\\0", x, 6), 1);
  assert_true(x[0] == 1 && x[4] == 1 && x[5] == 0);
  assert_int_equal(api_series_numbers("0.9765625\\0.9765625", x, 2), 1);
  assert_int_equal(api_series_numbers("1\\2", x, 3), 0);
  assert_int_equal(api_series_numbers("1\\2\\3\\4", x, 3), 0);
  assert_int_equal(api_series_numbers("1\\a\\3", x, 3), 0);
  assert_int_equal(api_series_numbers("", x, 1), 0);
  assert_int_equal(api_series_numbers(NULL, x, 1), 0);

  /* 5 axial slices 2.5 mm apart given out of order, feet first (z decreasing) */
  struct api_series_slice v[5];
  double z[5] = {-10.0, -2.5, -7.5, 0.0, -5.0};
  for (int i = 0; i < 5; i++) {
    memset(&v[i], 0, sizeof v[i]);
    v[i].rows = 256;
    v[i].columns = 512;
    v[i].has_ps = v[i].has_iop = v[i].has_ipp = 1;
    v[i].ps[0] = 0.8;
    v[i].ps[1] = 0.7;
    double iop[6] = {1, 0, 0, 0, 1, 0};
    memcpy(v[i].iop, iop, sizeof iop);
    v[i].ipp[0] = -100;
    v[i].ipp[1] = -120;
    v[i].ipp[2] = z[i];
  }
  struct api_series_geom g;
  api_series_geometry(v, 5, &g);
  assert_int_equal(g.known, 1);
  assert_int_equal(g.dims[0], 512);
  assert_int_equal(g.dims[1], 256);
  assert_int_equal(g.dims[2], 5);
  assert_true(g.has_slice_spacing && fabs(g.slice_spacing - 2.5) < 1e-9 && g.uniform);
  assert_true(fabs(g.spacing_mm[0] - 0.7) < 1e-12 && fabs(g.spacing_mm[1] - 0.8) < 1e-12);
  assert_true(fabs(g.normal[2] - 1) < 1e-12);
  /* an oblique orientation: the spacing is measured along the normal, not along z */
  double c = cos(0.3), s = sin(0.3);
  for (int i = 0; i < 5; i++) {
    double iop[6] = {1, 0, 0, 0, c, s};  /* normal (0, -s, c) */
    memcpy(v[i].iop, iop, sizeof iop);
    v[i].ipp[0] = 0;
    v[i].ipp[1] = -s * 3.0 * i;
    v[i].ipp[2] = c * 3.0 * i;
  }
  api_series_geometry(v, 5, &g);
  assert_int_equal(g.known, 1);
  assert_true(fabs(g.slice_spacing - 3.0) < 1e-9 && g.uniform);
  /* a gap: the mean step, flagged not uniform */
  v[4].ipp[1] = -s * 20.0;
  v[4].ipp[2] = c * 20.0;
  api_series_geometry(v, 5, &g);
  assert_true(g.known && !g.uniform && fabs(g.slice_spacing - 5.0) < 1e-9);
  /* one slice: no slice spacing */
  api_series_geometry(v, 1, &g);
  assert_true(g.known && !g.has_slice_spacing && g.dims[2] == 1);
  /* unknown, each with its reason */
  v[2].has_ps = 0;
  api_series_geometry(v, 5, &g);
  assert_int_equal(g.known, 0);
  assert_non_null(strstr(g.reason, "schema version 5"));
  v[2].has_ps = 1;
  v[3].rows = 128;
  api_series_geometry(v, 5, &g);
  assert_int_equal(g.known, 0);
  assert_non_null(strstr(g.reason, "Rows"));
  v[3].rows = 256;
  v[1].has_ipp = 0;
  api_series_geometry(v, 5, &g);
  assert_int_equal(g.known, 0);
  assert_non_null(strstr(g.reason, "ImagePositionPatient"));
  api_series_geometry(v, 0, &g);
  assert_int_equal(g.known, 0);
}

/* ---- the index's queries ---- */

static char dir[256], dbpath[300];
static struct idx *ix;

/* One instance of study st (patient pid/pname, date, accession), series se (modality), number n. */
static void put(const char *st, const char *pid, const char *pname, const char *date, const char *acc,
                const char *se, const char *mod, const char *sop, long n, double z)
{
  struct idx_instance in;
  memset(&in, 0, sizeof in);
  char pos[64], path[256];
  snprintf(pos, sizeof pos, "-10\\-20\\%g", z);
  snprintf(path, sizeof path, "dicom/%s/%s/%s.dcm", st, se, sop);
  in.patient_id = pid;
  in.patient_name = pname;
  in.study_uid = st;
  in.study_date = date;
  in.study_description = "desc";
  in.accession_number = acc;
  in.series_uid = se;
  in.modality = mod;
  in.series_description = "ser";
  in.has_series_number = 1;
  in.series_number = 1;
  in.sop_uid = sop;
  in.sop_class_uid = "1.2.840.10008.5.1.4.1.1.2";
  in.transfer_syntax_uid = "1.2.840.10008.1.2.1";
  in.has_instance_number = n >= 0;
  in.instance_number = n;
  in.image_position = pos;
  in.pixel_spacing = "0.5\\0.5";
  in.image_orientation = "1\\0\\0\\0\\1\\0";
  in.rows = 64;
  in.columns = 64;
  in.path = path;
  in.size = 1000 + n;
  in.hash = "0123456789abcdef0123456789abcdef";
  in.received_at = 1700000000.0 + n;
  char err[256];
  assert_int_equal(idx_put(ix, &in, IDX_PUT_NEW, err, sizeof err), 0);
}

static int setup(void **state)
{
  (void)state;
  if (tp_test_mkdtemp(dir, sizeof dir, "query")) return -1;
  snprintf(dbpath, sizeof dbpath, "%s/index.sqlite", dir);
  char err[256];
  if (idx_sqlite_open(dbpath, &ix, err, sizeof err)) return -1;
  put("1.2.1", "P1", "Doe^John", "20220110", "ACC1", "1.2.1.1", "CT", "1.2.1.1.3", 3, 5.0);
  put("1.2.1", "P1", "Doe^John", "20220110", "ACC1", "1.2.1.1", "CT", "1.2.1.1.1", 1, 0.0);
  put("1.2.1", "P1", "Doe^John", "20220110", "ACC1", "1.2.1.1", "CT", "1.2.1.1.2", 2, 2.5);
  put("1.2.1", "P1", "Doe^John", "20220110", "ACC1", "1.2.1.2", "SR", "1.2.1.2.1", -1, 0.0);
  put("1.2.2", "P2", "doe^jane", "20221208", "A%_1", "1.2.2.1", "MR", "1.2.2.1.1", 1, 0.0);
  put("1.2.3", "P[3]", "Roe^Richard", "20230301", "ACC3", "1.2.3.1", "CT", "1.2.3.1.1", 1, 0.0);
  put("1.2.4", "P4", "Nodate^X", "", "ACC4", "1.2.4.1", "OT", "1.2.4.1.1", 1, 0.0);
  return 0;
}

static int teardown(void **state)
{
  (void)state;
  idx_close(ix);
  tp_test_rmtree(dir);
  return 0;
}

struct got { int n; char uid[16][65]; struct idx_study s[16]; };

static int collect(void *arg, const struct idx_study *s)
{
  struct got *g = arg;
  if (g->n < 16) {
    snprintf(g->uid[g->n], sizeof g->uid[0], "%s", s->study_uid);
    g->s[g->n] = *s;
  }
  g->n++;
  return 0;
}

/* The UIDs matched by q, comma-separated, and the total. */
static const char *run(struct idx_study_query *q, int64_t *total)
{
  static char out[512];
  struct got g;
  memset(&g, 0, sizeof g);
  if (!q->limit) q->limit = 100;
  assert_int_equal(idx_query_studies(ix, q, collect, &g, total), 0);
  out[0] = 0;
  for (int i = 0; i < g.n && i < 16; i++) {
    if (i) strcat(out, ",");
    strcat(out, g.uid[i]);
  }
  return out;
}

static void studies(void **state)
{
  (void)state;
  struct idx_study_query q;
  int64_t total = -1;
  char p[64];
  memset(&q, 0, sizeof q);
  /* newest date first; the study without a date last */
  assert_string_equal(run(&q, &total), "1.2.3,1.2.2,1.2.1,1.2.4");
  assert_int_equal(total, 4);
  memset(&q, 0, sizeof q);
  q.limit = 2;
  q.offset = 1;
  assert_string_equal(run(&q, &total), "1.2.2,1.2.1");
  assert_int_equal(total, 4);
  memset(&q, 0, sizeof q);
  q.offset = 10;
  assert_string_equal(run(&q, &total), "");
  assert_int_equal(total, 4);

  memset(&q, 0, sizeof q);
  assert_int_equal(api_studies_glob("P?", p, sizeof p), 0);
  q.patient_id_glob = p;
  assert_string_equal(run(&q, &total), "1.2.2,1.2.1,1.2.4");
  assert_int_equal(total, 3);
  assert_int_equal(api_studies_glob("P[3]", p, sizeof p), 0);  /* "[" literal, not a set */
  assert_string_equal(run(&q, &total), "1.2.3");
  assert_int_equal(api_studies_glob("p1", p, sizeof p), 0);    /* IDs are case-sensitive */
  assert_string_equal(run(&q, &total), "");

  memset(&q, 0, sizeof q);
  assert_int_equal(api_studies_like("DOE^*", p, sizeof p), 0);  /* names are not */
  q.patient_name_like = p;
  assert_string_equal(run(&q, &total), "1.2.2,1.2.1");
  assert_int_equal(api_studies_like("*o?^*", p, sizeof p), 0);
  assert_string_equal(run(&q, &total), "1.2.3,1.2.2,1.2.1");

  memset(&q, 0, sizeof q);
  assert_int_equal(api_studies_glob("A%_1", p, sizeof p), 0);
  q.accession_glob = p;
  assert_string_equal(run(&q, &total), "1.2.2");
  memset(&q, 0, sizeof q);
  char l[64];
  assert_int_equal(api_studies_like("_oe^*", l, sizeof l), 0);  /* "_" literal: no match */
  q.patient_name_like = l;
  assert_string_equal(run(&q, &total), "");

  memset(&q, 0, sizeof q);
  q.modality_glob = "CT";
  assert_string_equal(run(&q, &total), "1.2.3,1.2.1");
  q.modality_glob = "S*";
  assert_string_equal(run(&q, &total), "1.2.1");

  memset(&q, 0, sizeof q);
  q.date_from = "20220110";
  q.date_to = "20221208";
  assert_string_equal(run(&q, &total), "1.2.2,1.2.1");
  q.date_from = NULL;
  assert_string_equal(run(&q, &total), "1.2.2,1.2.1");  /* an open start: no undated study */
  q.date_from = "20221209";
  q.date_to = NULL;
  assert_string_equal(run(&q, &total), "1.2.3");
  q.patient_id_glob = "P2";                           /* filters combine */
  assert_string_equal(run(&q, &total), "");
  assert_int_equal(total, 0);

  /* the row's aggregates */
  struct idx_study s;
  assert_int_equal(idx_study_get(ix, "1.2.1", &s), 0);
  assert_string_equal(s.patient_name, "Doe^John");
  assert_string_equal(s.study_date, "20220110");
  assert_string_equal(s.accession_number, "ACC1");
  assert_string_equal(s.modalities, "CT\\SR");
  assert_int_equal(s.n_series, 2);
  assert_int_equal(s.n_instances, 4);
  assert_int_equal(idx_study_get(ix, "9.9.9", &s), TP_ENOENT);
}

struct sgot { int n; struct idx_series s[8]; };
static int collect_series(void *arg, const struct idx_series *s)
{
  struct sgot *g = arg;
  if (g->n < 8) g->s[g->n] = *s;
  g->n++;
  return 0;
}

struct igot { int n; struct idx_inst in[8]; };
static int collect_inst(void *arg, const struct idx_inst *in)
{
  struct igot *g = arg;
  if (g->n < 8) g->in[g->n] = *in;
  g->n++;
  return 0;
}

static void series_and_instances(void **state)
{
  (void)state;
  struct sgot sg;
  memset(&sg, 0, sizeof sg);
  assert_int_equal(idx_study_series(ix, "1.2.1", collect_series, &sg), 0);
  assert_int_equal(sg.n, 2);
  assert_string_equal(sg.s[0].series_uid, "1.2.1.1");
  assert_string_equal(sg.s[0].modality, "CT");
  assert_string_equal(sg.s[0].description, "ser");
  assert_int_equal(sg.s[0].instances, 3);
  assert_int_equal(sg.s[0].stable, 0);
  assert_string_equal(sg.s[0].study_uid, "1.2.1");
  assert_int_equal(idx_study_series(ix, "9.9.9", collect_series, &sg), TP_ENOENT);

  struct idx_series s;
  assert_int_equal(idx_series_get(ix, "1.2.1.1", &s), 0);
  assert_true(s.has_number && s.number == 1);
  assert_string_equal(s.description, "ser");

  struct igot ig;
  int64_t total = -1;
  memset(&ig, 0, sizeof ig);
  assert_int_equal(idx_series_instances(ix, "1.2.1.1", -1, 0, collect_inst, &ig, &total), 0);
  assert_int_equal(ig.n, 3);
  assert_int_equal(total, 3);
  for (int i = 0; i < 3; i++) assert_int_equal(ig.in[i].instance_number, i + 1);  /* by InstanceNumber */
  assert_string_equal(ig.in[0].sop_uid, "1.2.1.1.1");
  assert_string_equal(ig.in[0].pixel_spacing, "0.5\\0.5");
  assert_string_equal(ig.in[0].image_orientation, "1\\0\\0\\0\\1\\0");
  assert_string_equal(ig.in[1].image_position, "-10\\-20\\2.5");
  assert_string_equal(ig.in[2].path, "dicom/1.2.1/1.2.1.1/1.2.1.1.3.dcm");
  assert_int_equal(ig.in[2].size, 1003);
  memset(&ig, 0, sizeof ig);
  assert_int_equal(idx_series_instances(ix, "1.2.1.1", 1, 1, collect_inst, &ig, &total), 0);
  assert_int_equal(ig.n, 1);
  assert_int_equal(total, 3);
  assert_string_equal(ig.in[0].sop_uid, "1.2.1.1.2");
  memset(&ig, 0, sizeof ig);
  assert_int_equal(idx_series_instances(ix, "1.2.1.2", -1, 0, collect_inst, &ig, NULL), 0);
  assert_int_equal(ig.n, 1);
  assert_int_equal(ig.in[0].has_instance_number, 0);
  assert_int_equal(idx_series_instances(ix, "9.9", -1, 0, collect_inst, &ig, NULL), TP_ENOENT);

  struct idx_inst in;
  assert_int_equal(idx_instance_get(ix, "1.2.2.1.1", &in), 0);
  assert_string_equal(in.series_uid, "1.2.2.1");
  assert_string_equal(in.hash, "0123456789abcdef0123456789abcdef");
  assert_true(in.received_at > 1700000000.0);
  assert_int_equal(idx_instance_get(ix, "1.2.2.1.9", &in), TP_ENOENT);
}

/* Many threads at once, more than the index has reader connections: every answer complete. */
static void *hammer(void *arg)
{
  (void)arg;
  long bad = 0;
  for (int i = 0; i < 300; i++) {
    struct idx_study_query q;
    memset(&q, 0, sizeof q);
    q.limit = 100;
    struct got g;
    memset(&g, 0, sizeof g);
    int64_t total = 0;
    if (idx_query_studies(ix, &q, collect, &g, &total) || g.n != 4 || total != 4) bad++;
    struct idx_study s;
    if (idx_study_get(ix, "1.2.1", &s) || s.n_instances != 4) bad++;
  }
  return (void *)bad;
}

static void concurrent(void **state)
{
  (void)state;
  pthread_t t[8];
  for (int i = 0; i < 8; i++) assert_int_equal(pthread_create(&t[i], NULL, hammer, NULL), 0);
  long bad = 0;
  for (int i = 0; i < 8; i++) {
    void *r;
    pthread_join(t[i], &r);
    bad += (long)r;
  }
  assert_int_equal(bad, 0);
}

/* The generation moves with every committed write, and two opens never share one. */
static void generations(void **state)
{
  (void)state;
  uint64_t g0, g1, g2, h;
  assert_int_equal(idx_generation(ix, &g0), 0);
  assert_int_equal(idx_generation(ix, &g1), 0);
  assert_true(g0 == g1);
  put("1.2.9", "P9", "Gen^X", "20200101", "A9", "1.2.9.1", "CT", "1.2.9.1.1", 1, 0.0);
  assert_int_equal(idx_generation(ix, &g2), 0);
  assert_true(g2 != g1);
  /* the list's per-study aggregates follow a write to the study, from every connection */
  for (int round = 0; round < 2; round++) {
    struct idx_study_query q;
    memset(&q, 0, sizeof q);
    q.patient_id_glob = "P1";
    for (int k = 0; k < 8; k++) {  /* more calls than connections: each one's copy is checked */
      struct got g;
      memset(&g, 0, sizeof g);
      q.limit = 10;
      assert_int_equal(idx_query_studies(ix, &q, collect, &g, NULL), 0);
      assert_int_equal(g.n, 1);
      assert_int_equal(g.s[0].n_instances, 4 + round);
      assert_int_equal(g.s[0].n_series, 2 + round);
      assert_string_equal(g.s[0].modalities, round ? "CT\\MR\\SR" : "CT\\SR");
    }
    if (!round) put("1.2.1", "P1", "Doe^John", "20220110", "ACC1", "1.2.1.3", "MR", "1.2.1.3.1", 1, 0.0);
  }
  char d2[256], p2[300], err[256];
  struct idx *other;
  assert_int_equal(tp_test_mkdtemp(d2, sizeof d2, "query2"), 0);
  snprintf(p2, sizeof p2, "%s/index.sqlite", d2);
  assert_int_equal(idx_sqlite_open(p2, &other, err, sizeof err), 0);
  assert_int_equal(idx_generation(other, &h), 0);
  assert_true(h != g0 && h != g2);
  idx_close(other);
  tp_test_rmtree(d2);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(glob_like),
    cmocka_unit_test(dates_and_ints),
    cmocka_unit_test(geometry),
    cmocka_unit_test(studies),
    cmocka_unit_test(series_and_instances),
    cmocka_unit_test(concurrent),
    cmocka_unit_test(generations),
  };
  return cmocka_run_group_tests(tests, setup, teardown);
}
