/* Unit tests of proto/jobspec.c: a valid spec parses and round-trips through jobspec_write; each
 * kind of bad field is refused with TP_EJOB and a message that names the field; file names that
 * could leave series_dir are refused; params are checked per profile and key; the canonical
 * params text is the same for the same values in another key order or number spelling, and
 * differs when a value differs; params.mesh.clean's thresholds are accepted in range and refused
 * with a message naming the key otherwise. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <cmocka.h>

#include "jobspec.h"
#include "seg.h"
#include "tp_err.h"

static const char *const good =
  "{\"version\":1,\"job_id\":9007199254740991,\"series_uid\":\"1.2.840.113619.2.1\",\"series_dir\":\"/data/dicom/1.2/1.2.3\","
  "\"files\":[\"a.dcm\",\"b.dcm\",\"c\"],\"profile\":\"ct-organ\","
  "\"params\":{\"seed_mm\":[-10.5,20,30.25],\"lbf\":{\"sigma\":2.5,\"max_iter\":100,\"coarse\":false},"
  "\"mesh\":{\"label\":1,\"edge_mm\":3,\"radius_edge\":2,\"min_dihedral\":15,"
  "\"clean\":{\"min_component_mm3\":500,\"fill_cavities\":false,\"close_mm\":2}},\"method\":\"lbf\"},"
  "\"output_dir\":\"/data/results/1.2.3/ct-organ\",\"stages\":[\"mask\",\"mesh\"],\"threads\":4,"
  "\"limits\":{\"memory_mb\":2048,\"nice\":10,\"timeout_s\":600},\"parent_pid\":4242}";

static void test_valid_roundtrip(void **state)
{
  (void)state;
  struct jobspec a, b;
  char err[256] = "";
  assert_int_equal(jobspec_parse(good, &a, err, sizeof err), 0);
  assert_int_equal(a.job_id, 9007199254740991LL); /* 2^53 - 1, exact through write */
  assert_string_equal(a.series_uid, "1.2.840.113619.2.1");
  assert_string_equal(a.series_dir, "/data/dicom/1.2/1.2.3");
  assert_int_equal(a.nfiles, 3);
  assert_string_equal(a.files[2], "c");
  assert_string_equal(a.profile, "ct-organ");
  assert_int_equal(a.stages, JOBSPEC_STAGE_MASK | JOBSPEC_STAGE_MESH);
  assert_int_equal(a.threads, 4);
  assert_int_equal(a.memory_mb, 2048);
  assert_int_equal(a.nice, 10);
  assert_int_equal(a.timeout_s, 600);
  assert_int_equal(a.parent_pid, 4242);
  char *txt = jobspec_write(&a);
  assert_non_null(txt);
  assert_int_equal(jobspec_parse(txt, &b, err, sizeof err), 0);
  assert_int_equal(b.job_id, a.job_id);
  assert_string_equal(b.series_uid, a.series_uid);
  assert_string_equal(b.series_dir, a.series_dir);
  assert_string_equal(b.output_dir, a.output_dir);
  assert_int_equal(b.nfiles, a.nfiles);
  for (size_t i = 0; i < a.nfiles; i++) assert_string_equal(b.files[i], a.files[i]);
  assert_int_equal(b.stages, a.stages);
  assert_int_equal(b.threads, a.threads);
  assert_int_equal(b.memory_mb, a.memory_mb);
  assert_int_equal(b.nice, a.nice);
  assert_int_equal(b.timeout_s, a.timeout_s);
  assert_int_equal(b.parent_pid, a.parent_pid);
  char *ca = jobspec_params_canon(a.params), *cb = jobspec_params_canon(b.params);
  assert_string_equal(ca, cb);
  free(ca);
  free(cb);
  free(txt);
  jobspec_free(&a);
  jobspec_free(&b);
  jobspec_free(&b); /* a zeroed spec is a no-op */
  jobspec_free(NULL);

  /* the minimal spec: defaults for threads, limits, params */
  const char *min = "{\"version\":1,\"job_id\":1,\"series_uid\":\"1.2\",\"series_dir\":\"/s\",\"files\":[\"x\"],"
                    "\"profile\":\"generic\",\"output_dir\":\"/o\",\"stages\":[\"mask\"]}";
  assert_int_equal(jobspec_parse(min, &a, err, sizeof err), 0);
  assert_int_equal(a.threads, 1);
  assert_int_equal(a.memory_mb, 0);
  assert_int_equal(a.parent_pid, 0);
  assert_non_null(a.params);
  char *c = jobspec_params_canon(a.params);
  assert_string_equal(c, "{}");
  free(c);
  jobspec_free(&a);
}

/* Replaces the first occurrence of from in good by to and expects TP_EJOB naming field. */
static void expect_bad(const char *from, const char *to, const char *field)
{
  const char *p = strstr(good, from);
  assert_non_null(p);
  char txt[4096];
  snprintf(txt, sizeof txt, "%.*s%s%s", (int)(p - good), good, to, p + strlen(from));
  struct jobspec js;
  char err[256] = "";
  int rc = jobspec_parse(txt, &js, err, sizeof err);
  if (rc != TP_EJOB || strncmp(err, field, strlen(field)))
    fail_msg("%s -> %s: rc %d, err '%s', expected TP_EJOB naming '%s'", from, to, rc, err, field);
  assert_null(js.params); /* nothing left allocated in *out */
  assert_null(js.files);
}

static void test_invalid_fields(void **state)
{
  (void)state;
  expect_bad("\"version\":1", "\"version\":2", "version");
  expect_bad("\"job_id\":9007199254740991", "\"job_id\":0", "job_id");
  expect_bad("\"job_id\":9007199254740991", "\"job_id\":9007199254740992", "job_id");
  expect_bad("\"job_id\":9007199254740991", "\"job_id\":1.5", "job_id");
  expect_bad("\"job_id\":9007199254740991", "\"job_id\":\"17\"", "job_id");
  expect_bad("\"series_uid\":\"1.2.840.113619.2.1\"", "\"series_uid\":\"1..2\"", "series_uid");
  expect_bad("\"series_uid\":\"1.2.840.113619.2.1\"", "\"series_uid\":\"../etc\"", "series_uid");
  expect_bad("\"series_dir\":\"/data/dicom/1.2/1.2.3\"", "\"series_dir\":\"rel/dir\"", "series_dir");
  expect_bad("\"series_dir\":\"/data/dicom/1.2/1.2.3\"", "\"series_dir\":\"/data/../etc\"", "series_dir");
  expect_bad("\"files\":[\"a.dcm\",\"b.dcm\",\"c\"]", "\"files\":[]", "files");
  expect_bad("\"files\":[\"a.dcm\",\"b.dcm\",\"c\"]", "\"files\":\"a.dcm\"", "files");
  expect_bad("\"profile\":\"ct-organ\"", "\"profile\":\"ct-lung\"", "profile");
  expect_bad("\"output_dir\":\"/data/results/1.2.3/ct-organ\"", "\"output_dir\":\"\"", "output_dir");
  expect_bad("\"stages\":[\"mask\",\"mesh\"]", "\"stages\":[\"mesh\"]", "stages");
  expect_bad("\"stages\":[\"mask\",\"mesh\"]", "\"stages\":[\"mask\",\"mask\"]", "stages");
  expect_bad("\"stages\":[\"mask\",\"mesh\"]", "\"stages\":[\"mask\",\"volume\"]", "stages");
  expect_bad("\"stages\":[\"mask\",\"mesh\"]", "\"stages\":[]", "stages");
  expect_bad("\"threads\":4", "\"threads\":0", "threads");
  expect_bad("\"threads\":4", "\"threads\":1000", "threads");
  expect_bad("\"memory_mb\":2048", "\"memory_mb\":-1", "limits.memory_mb");
  expect_bad("\"nice\":10", "\"nice\":20", "limits.nice");
  expect_bad("\"timeout_s\":600", "\"timeout_s\":1e9", "limits.timeout_s");
  expect_bad("\"timeout_s\":600", "\"timeout_s\":600,\"cpu\":1", "limits.cpu");
  expect_bad("\"threads\":4", "\"threads\":4,\"priority\":1", "priority");
  expect_bad("\"version\":1,", "", "version");            /* required */
  expect_bad("\"output_dir\":\"/data/results/1.2.3/ct-organ\",", "", "output_dir");
  expect_bad("\"threads\":4", "\"threads\":4,\"threads\":5", "spec"); /* duplicate key */
  /* params, each key and range */
  expect_bad("\"seed_mm\":[-10.5,20,30.25]", "\"seed_mm\":[1,2]", "params.seed_mm");
  expect_bad("\"seed_mm\":[-10.5,20,30.25]", "\"seed_mm\":[1,2,\"3\"]", "params.seed_mm");
  expect_bad("\"seed_mm\":[-10.5,20,30.25]", "\"seed_mm\":[1,2,1e999]", "params.seed_mm");
  expect_bad("\"seed_mm\":[-10.5,20,30.25],", "", "params.seed_mm"); /* required for ct-organ */
  expect_bad("\"sigma\":2.5", "\"sigma\":0", "params.lbf.sigma");
  expect_bad("\"sigma\":2.5", "\"sigma\":51", "params.lbf.sigma");
  expect_bad("\"sigma\":2.5", "\"sigma\":\"2\"", "params.lbf.sigma");
  expect_bad("\"sigma\":2.5", "\"sigm\":2.5", "params.lbf.sigm");
  expect_bad("\"max_iter\":100", "\"max_iter\":10.5", "params.lbf.max_iter");
  expect_bad("\"coarse\":false", "\"coarse\":0", "params.lbf.coarse");
  expect_bad("\"label\":1", "\"label\":256", "params.mesh.label");
  expect_bad("\"edge_mm\":3", "\"edge_mm\":-3", "params.mesh.edge_mm");
  expect_bad("\"radius_edge\":2", "\"radius_edge\":101", "params.mesh.radius_edge");
  expect_bad("\"min_dihedral\":15", "\"min_dihedral\":31", "params.mesh.min_dihedral");
  expect_bad("\"min_dihedral\":15", "\"min_dihedral\":15,\"max_steiner\":0", "params.mesh.max_steiner");
  expect_bad("\"min_dihedral\":15", "\"min_dihedral\":15,\"max_steiner\":2.5", "params.mesh.max_steiner");
  expect_bad("\"method\":\"lbf\"", "\"method\":\"magic\"", "params.method");
  expect_bad("\"method\":\"lbf\"", "\"method\":\"lbf\",\"extra\":1", "params.extra");
  expect_bad("\"lbf\":{\"sigma\":2.5,\"max_iter\":100,\"coarse\":false}", "\"lbf\":3", "params.lbf");
  /* not JSON, not an object */
  struct jobspec js;
  char err[256];
  assert_int_equal(jobspec_parse("{\"version\":1,", &js, err, sizeof err), TP_EJOB);
  assert_int_equal(jobspec_parse("[1,2]", &js, err, sizeof err), TP_EJOB);
  assert_int_equal(jobspec_parse("", &js, err, sizeof err), TP_EJOB);
}

static void test_traversal_names(void **state)
{
  (void)state;
  expect_bad("\"c\"]", "\"../c\"]", "files[2]");
  expect_bad("\"c\"]", "\"..\"]", "files[2]");
  expect_bad("\"c\"]", "\".\"]", "files[2]");
  expect_bad("\"c\"]", "\"\"]", "files[2]");
  expect_bad("\"c\"]", "\"/etc/passwd\"]", "files[2]");
  expect_bad("\"c\"]", "\"sub/c\"]", "files[2]");
  expect_bad("\"c\"]", "\"c\\/d\"]", "files[2]"); /* JSON's escaped slash is a slash */
  expect_bad("\"c\"]", "7]", "files[2]");
  /* "a\u0000b" would be cut to "a" by cJSON: refused before that */
  expect_bad("\"c\"]", "\"a\\u0000b\"]", "spec");
  /* an escaped backslash followed by the text u0000 is a plain name */
  const char *p = strstr(good, "\"c\"]");
  char txt[4096];
  snprintf(txt, sizeof txt, "%.*s\"x\\\\u0000\"]%s", (int)(p - good), good, p + 4);
  struct jobspec js;
  char err[256] = "";
  assert_int_equal(jobspec_parse(txt, &js, err, sizeof err), 0);
  assert_string_equal(js.files[2], "x\\u0000");
  jobspec_free(&js);
  /* a name of 256 bytes is over NAME_MAX */
  char longname[300];
  memset(longname, 'a', 256);
  longname[256] = 0;
  char to[320];
  snprintf(to, sizeof to, "\"%s\"]", longname);
  expect_bad("\"c\"]", to, "files[2]");
}

static void test_check_params(void **state)
{
  (void)state;
  char err[256] = "";
  assert_int_equal(jobspec_check_params("generic", NULL, err, sizeof err), 0);
  assert_int_equal(jobspec_check_params("ct-organ", NULL, err, sizeof err), TP_EJOB);
  assert_string_equal(err, "params.seed_mm: required for profile ct-organ");
  assert_int_equal(jobspec_check_params("nope", NULL, err, sizeof err), TP_EPROFILE);
  cJSON *p = cJSON_Parse("{\"lbf\":{\"sigma\":0.05}}");
  assert_int_equal(jobspec_check_params("mr-brain", p, err, sizeof err), TP_EJOB);
  assert_string_equal(err, "params.lbf.sigma: must be a number in 0.1..50");
  cJSON_Delete(p);
  p = cJSON_Parse("{\"method\":\"region\"}");
  assert_int_equal(jobspec_check_params("generic", p, err, sizeof err), TP_EJOB);
  assert_string_equal(err, "params.seed_mm: required for method region");
  cJSON_Delete(p);
  p = cJSON_Parse("{\"method\":\"graphcut\"}");
  assert_int_equal(jobspec_check_params("generic", p, err, sizeof err), TP_EJOB);
  assert_string_equal(err, "params.seed_mm: required for method graphcut");
  cJSON_Delete(p);
  /* every method `segment --method` knows is a method a job may ask for (the two lists agree) */
  for (int m = 1; strcmp(seg_method_name((enum seg_method)m), "?"); m++) {
    char js[160];
    snprintf(js, sizeof js, "{\"method\":\"%s\",\"seed_mm\":[0,0,0]}", seg_method_name((enum seg_method)m));
    p = cJSON_Parse(js);
    err[0] = 0;
    if (jobspec_check_params("generic", p, err, sizeof err)) fail_msg("%s refused: %s", js, err);
    cJSON_Delete(p);
  }
  assert_true(jobspec_profile_known("mr-brain"));
  assert_false(jobspec_profile_known("MR-BRAIN"));
  const char *const *pr = jobspec_profiles();
  int n = 0;
  while (pr[n]) n++;
  assert_int_equal(n, 4);
}

/* jobspec_check_params on params; 0 expected when msg is NULL, else TP_EJOB with exactly msg */
static void expect_params(const char *profile, const char *params, const char *msg)
{
  cJSON *p = cJSON_Parse(params);
  assert_non_null(p);
  char err[256] = "";
  int rc = jobspec_check_params(profile, p, err, sizeof err);
  cJSON_Delete(p);
  if (!msg && rc) fail_msg("%s refused (%d): %s", params, rc, err);
  if (msg && (rc != TP_EJOB || strcmp(err, msg))) fail_msg("%s: rc %d, err '%s', expected '%s'", params, rc, err, msg);
}

/* params.mesh.clean: the cleaning's thresholds of struct clean_opts, each key's type and range
 * (those of `mesh --min-component-mm3` etc.), unknown keys refused */
static void test_clean_params(void **state)
{
  (void)state;
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{}}}", NULL);
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"enabled\":false}}}", NULL);
  expect_params("generic", "{\"mesh\":{\"label\":1,\"clean\":{\"enabled\":true,\"min_component_mm3\":0,"
                "\"fill_cavities\":false,\"close_mm\":50,\"open_mm\":0.5,\"max_piece_mm3\":1e9}}}", NULL);
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"min_component_mm3\":-1}}}",
                "params.mesh.clean.min_component_mm3: must be a number in 0..1e+09");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"max_piece_mm3\":2e9}}}",
                "params.mesh.clean.max_piece_mm3: must be a number in 0..1e+09");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"close_mm\":51}}}",
                "params.mesh.clean.close_mm: must be a number in 0..50");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"open_mm\":\"2\"}}}",
                "params.mesh.clean.open_mm: must be a number in 0..50");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"open_mm\":null}}}",
                "params.mesh.clean.open_mm: must be a number in 0..50");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"fill_cavities\":1}}}",
                "params.mesh.clean.fill_cavities: must be true or false");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"enabled\":\"no\"}}}",
                "params.mesh.clean.enabled: must be true or false");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"min_comp\":5}}}",
                "params.mesh.clean.min_comp: unknown key");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":{\"close_mm\":1,\"close_mm\":2}}}",
                "params.mesh.clean.close_mm: duplicate key");
  expect_params("ct-bone", "{\"mesh\":{\"clean\":false}}", "params.mesh.clean: must be an object");
  /* the cleaning's keys belong under clean, not beside mesh's own */
  expect_params("ct-bone", "{\"mesh\":{\"close_mm\":2}}", "params.mesh.close_mm: unknown key");
  /* and a whole spec refuses them the same way */
  expect_bad("\"close_mm\":2", "\"close_mm\":-2", "params.mesh.clean.close_mm");
  expect_bad("\"fill_cavities\":false", "\"fill_cavities\":\"false\"", "params.mesh.clean.fill_cavities");
  /* the canonical text sorts the nested keys too: one job for one set of thresholds */
  cJSON *a = cJSON_Parse("{\"mesh\":{\"clean\":{\"open_mm\":1,\"close_mm\":2.0}}}");
  cJSON *b = cJSON_Parse("{\"mesh\":{\"clean\":{\"close_mm\":2,\"open_mm\":1e0}}}");
  char *ca = jobspec_params_canon(a), *cb = jobspec_params_canon(b);
  assert_string_equal(ca, "{\"mesh\":{\"clean\":{\"close_mm\":2,\"open_mm\":1}}}");
  assert_string_equal(ca, cb);
  free(ca);
  free(cb);
  cJSON_Delete(a);
  cJSON_Delete(b);
}

static void test_canon(void **state)
{
  (void)state;
  cJSON *a = cJSON_Parse("{\"seed_mm\":[1,2.5,-3],\"lbf\":{\"sigma\":2,\"nu\":0.1},\"mesh\":{\"label\":1}}");
  cJSON *b = cJSON_Parse("{ \"mesh\" : {\"label\":1.0}, \"lbf\":{\"nu\":1e-1,\"sigma\":2.0},"
                         "\"seed_mm\":[1e0, 25e-1, -3.000]}");
  cJSON *c = cJSON_Parse("{\"seed_mm\":[1,2.5,-3],\"lbf\":{\"sigma\":2,\"nu\":0.10000001},\"mesh\":{\"label\":1}}");
  char *ca = jobspec_params_canon(a), *cb = jobspec_params_canon(b), *cc = jobspec_params_canon(c);
  assert_string_equal(ca, "{\"lbf\":{\"nu\":0.1,\"sigma\":2},\"mesh\":{\"label\":1},\"seed_mm\":[1,2.5,-3]}");
  assert_string_equal(ca, cb);
  assert_string_not_equal(ca, cc);
  char *cn = jobspec_params_canon(NULL);
  assert_string_equal(cn, "{}");
  /* -0 and 0 are one value; 1/3 prints so that it reads back exactly */
  cJSON *d = cJSON_Parse("{\"x\":[-0,0.3333333333333333,1e300]}");
  char *cd = jobspec_params_canon(d);
  assert_string_equal(cd, "{\"x\":[0,0.3333333333333333,1e+300]}");
  free(ca);
  free(cb);
  free(cc);
  free(cn);
  free(cd);
  cJSON_Delete(a);
  cJSON_Delete(b);
  cJSON_Delete(c);
  cJSON_Delete(d);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_valid_roundtrip), cmocka_unit_test(test_invalid_fields),
    cmocka_unit_test(test_traversal_names), cmocka_unit_test(test_check_params),
    cmocka_unit_test(test_clean_params), cmocka_unit_test(test_canon),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
