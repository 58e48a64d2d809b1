/* Unit tests of proto/wevent.c: every event kind written and parsed back to the same fields (and
 * stage_done's figures written); garbage lines refused with TP_EINVAL and a reason - not JSON,
 * unknown event, missing or unknown keys, wrong types, out-of-range and non-finite numbers,
 * over-long strings, bad hashes and names, NUL bytes, over-long lines - and no crash on every
 * prefix of a valid line or on random bytes. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <cmocka.h>

#include "tp_err.h"
#include "wevent.h"

/* Writes ev to a memory stream and returns the line (without its newline; caller frees). */
static char *write_line(const struct wevent *ev, const cJSON *fig, int *rc)
{
  char *buf = NULL;
  size_t n = 0;
  FILE *f = open_memstream(&buf, &n);
  assert_non_null(f);
  *rc = wevent_write(f, ev, fig);
  fclose(f);
  if (n && buf[n - 1] == '\n') buf[n - 1] = 0;
  else if (!*rc) fail_msg("line without a newline: %s", buf);
  return buf;
}

static void roundtrip(const struct wevent *ev, const cJSON *fig, struct wevent *back)
{
  int rc;
  char *line = write_line(ev, fig, &rc);
  assert_int_equal(rc, 0);
  assert_null(strchr(line, '\n'));
  char err[256] = "";
  rc = wevent_parse(line, strlen(line), back, err, sizeof err);
  if (rc) fail_msg("%s: %s", line, err);
  assert_int_equal(back->kind, ev->kind);
  assert_int_equal(back->job_id, ev->job_id);
  assert_string_equal(back->stage, ev->stage);
  free(line);
}

static void test_roundtrip(void **state)
{
  (void)state;
  struct wevent ev, back;
  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_START;
  ev.job_id = 17;
  ev.pid = 1234;
  strcpy(ev.version, "0.1.0");
  roundtrip(&ev, NULL, &back);
  assert_int_equal(back.pid, 1234);
  assert_string_equal(back.version, "0.1.0");

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_PROGRESS;
  ev.job_id = 9007199254740991LL; /* 2^53 - 1: the largest exact id */
  strcpy(ev.stage, "segment");
  ev.fraction = 0.4200000000000001;
  roundtrip(&ev, NULL, &back);
  assert_true(back.fraction == ev.fraction);
  assert_int_equal(back.job_id, 9007199254740991LL);

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_STAGE_DONE;
  ev.job_id = 3;
  strcpy(ev.stage, "tetrahedra");
  ev.seconds = 3.25;
  cJSON *fig = cJSON_Parse("{\"tets\":30823,\"degraded\":false}");
  int rc;
  char *line = write_line(&ev, fig, &rc);
  assert_int_equal(rc, 0);
  assert_non_null(strstr(line, "\"figures\":{\"tets\":30823,\"degraded\":false}"));
  assert_int_equal(wevent_parse(line, strlen(line), &back, NULL, 0), 0);
  assert_true(back.seconds == 3.25);
  free(line);
  cJSON_Delete(fig);

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_WARNING;
  ev.job_id = 3;
  strcpy(ev.stage, "tetrahedra");
  strcpy(ev.message, "degraded: quality stage failed (\"x\"\\ \t)");
  roundtrip(&ev, NULL, &back);
  assert_string_equal(back.message, ev.message);

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_RESULT;
  ev.job_id = 5;
  ev.seconds = 12.5;
  ev.degraded = 1;
  ev.nfiles = 3;
  const char *kinds[] = {"mask", "mesh", "report"}, *names[] = {"mask.nii.gz", "mesh.vtu", "report.json"};
  for (int i = 0; i < 3; i++) {
    strcpy(ev.files[i].kind, kinds[i]);
    strcpy(ev.files[i].name, names[i]);
    ev.files[i].size = 1000 * (i + 1);
    snprintf(ev.files[i].hash, sizeof ev.files[i].hash, "%032x", 0xabc0 + i);
  }
  roundtrip(&ev, NULL, &back);
  assert_int_equal(back.degraded, 1);
  assert_int_equal(back.nfiles, 3);
  for (int i = 0; i < 3; i++) {
    assert_string_equal(back.files[i].kind, ev.files[i].kind);
    assert_string_equal(back.files[i].name, ev.files[i].name);
    assert_int_equal(back.files[i].size, ev.files[i].size);
    assert_string_equal(back.files[i].hash, ev.files[i].hash);
  }
  assert_true(back.seconds == 12.5);

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_ERROR;
  ev.job_id = 5;
  strcpy(ev.stage, "segment");
  strcpy(ev.code, "TP_ESEED");
  ev.exit_status = 81;
  strcpy(ev.message, "seed outside the volume");
  roundtrip(&ev, NULL, &back);
  assert_string_equal(back.code, "TP_ESEED");
  assert_int_equal(back.exit_status, 81);
  assert_string_equal(back.message, ev.message);
  /* an error without a stage and without a job (a spec too broken to name one) */
  ev.stage[0] = 0;
  ev.job_id = 0;
  roundtrip(&ev, NULL, &back);

  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_STAGE;
  ev.job_id = 1;
  strcpy(ev.stage, "volume");
  roundtrip(&ev, NULL, &back);
  assert_string_equal(wevent_kind_name(WEV_STAGE_DONE), "stage_done");
}

static void test_write_refuses(void **state)
{
  (void)state;
  struct wevent ev;
  int rc;
  memset(&ev, 0, sizeof ev);
  ev.kind = WEV_PROGRESS;
  ev.job_id = 1;
  strcpy(ev.stage, "segment");
  ev.fraction = NAN;
  free(write_line(&ev, NULL, &rc));
  assert_int_equal(rc, TP_EINVAL);
  ev.fraction = 0.5;
  strcpy(ev.stage, "painting"); /* not a stage */
  free(write_line(&ev, NULL, &rc));
  assert_int_equal(rc, TP_EINVAL);
  strcpy(ev.stage, "segment");
  ev.job_id = 0; /* job 0 only on an error line */
  free(write_line(&ev, NULL, &rc));
  assert_int_equal(rc, TP_EINVAL);
}

static void expect_refused(const char *line, const char *why)
{
  struct wevent ev;
  char err[256] = "";
  int rc = wevent_parse(line, strlen(line), &ev, err, sizeof err);
  if (rc != TP_EINVAL) fail_msg("accepted (%d): %s", rc, line);
  if (why && !strstr(err, why)) fail_msg("%s: reason '%s', expected '%s'", line, err, why);
}

static void test_garbage(void **state)
{
  (void)state;
  expect_refused("", "not JSON");
  expect_refused("hello", "not JSON");
  expect_refused("{\"event\":\"start\",\"job\":1,\"pid\":2,\"version\":\"1\"", "not JSON");
  expect_refused("[1,2,3]", "not a JSON object");
  expect_refused("{\"event\":\"start\",\"job\":1,\"pid\":2,\"version\":\"1\"} {}", "text after");
  expect_refused("{\"job\":1}", "\"event\"");
  expect_refused("{\"event\":\"explode\",\"job\":1}", "unknown event");
  expect_refused("{\"event\":7,\"job\":1}", "\"event\"");
  expect_refused("{\"event\":\"start\",\"job\":1,\"pid\":2}", "\"version\" missing");
  expect_refused("{\"event\":\"start\",\"pid\":2,\"version\":\"1\"}", "\"job\"");
  expect_refused("{\"event\":\"start\",\"job\":0,\"pid\":2,\"version\":\"1\"}", "\"job\"");
  expect_refused("{\"event\":\"start\",\"job\":1.5,\"pid\":2,\"version\":\"1\"}", "\"job\"");
  expect_refused("{\"event\":\"start\",\"job\":\"1\",\"pid\":2,\"version\":\"1\"}", "\"job\"");
  expect_refused("{\"event\":\"start\",\"job\":1,\"pid\":2,\"version\":\"1\",\"x\":1}", "unknown key");
  expect_refused("{\"event\":\"start\",\"job\":1,\"job\":2,\"pid\":2,\"version\":\"1\"}", "duplicate");
  expect_refused("{\"event\":\"start\",\"job\":1,\"pid\":2,\"version\":\"0123456789012345678901234567890123\"}",
                 "longer than");
  expect_refused("{\"event\":\"progress\",\"job\":1,\"stage\":\"segment\",\"fraction\":1e999}", "\"fraction\"");
  expect_refused("{\"event\":\"progress\",\"job\":1,\"stage\":\"segment\",\"fraction\":-1e999}", "\"fraction\"");
  expect_refused("{\"event\":\"progress\",\"job\":1,\"stage\":\"segment\",\"fraction\":1.5}", "\"fraction\"");
  expect_refused("{\"event\":\"progress\",\"job\":1,\"stage\":\"segment\",\"fraction\":null}", "\"fraction\"");
  expect_refused("{\"event\":\"progress\",\"job\":1,\"stage\":\"paint\",\"fraction\":0.5}", "unknown stage");
  expect_refused("{\"event\":\"stage_done\",\"job\":1,\"stage\":\"segment\",\"seconds\":-1}", "\"seconds\"");
  expect_refused("{\"event\":\"stage_done\",\"job\":1,\"stage\":\"segment\",\"seconds\":1,\"figures\":3}",
                 "figures");
  expect_refused("{\"event\":\"result\",\"job\":1,\"seconds\":1,\"degraded\":0,\"files\":[]}", "degraded");
  expect_refused("{\"event\":\"result\",\"job\":1,\"seconds\":1,\"degraded\":false,\"files\":{}}", "files");
  const char *f = "{\"event\":\"result\",\"job\":1,\"seconds\":1,\"degraded\":false,\"files\":[%s]}";
  char line[2048];
  snprintf(line, sizeof line, f, "{\"kind\":\"mask\",\"name\":\"../mask\",\"size\":1,\"hash\":\"0123456789abcdef0123456789abcdef\"}");
  expect_refused(line, "plain file name");
  snprintf(line, sizeof line, f, "{\"kind\":\"mask\",\"name\":\"m\",\"size\":1,\"hash\":\"0123456789ABCDEF0123456789abcdef\"}");
  expect_refused(line, "hash");
  snprintf(line, sizeof line, f, "{\"kind\":\"mask\",\"name\":\"m\",\"size\":1,\"hash\":\"0123\"}");
  expect_refused(line, "hash");
  snprintf(line, sizeof line, f, "{\"kind\":\"blob\",\"name\":\"m\",\"size\":1,\"hash\":\"0123456789abcdef0123456789abcdef\"}");
  expect_refused(line, "kind");
  snprintf(line, sizeof line, f, "{\"kind\":\"mask\",\"name\":\"m\",\"size\":-1,\"hash\":\"0123456789abcdef0123456789abcdef\"}");
  expect_refused(line, "size");
  snprintf(line, sizeof line, f,
           "{},{},{},{},{}"); /* more than WEVENT_MAX_FILES, each bad anyway: the first refuses */
  expect_refused(line, NULL);
  expect_refused("{\"event\":\"error\",\"job\":1,\"code\":\"ESEED\",\"exit\":81,\"message\":\"m\"}", "code");
  expect_refused("{\"event\":\"error\",\"job\":1,\"code\":\"TP_ESEED\",\"exit\":0,\"message\":\"m\"}", "exit");
  expect_refused("{\"event\":\"error\",\"job\":1,\"code\":\"TP_ESEED\",\"exit\":256,\"message\":\"m\"}", "exit");
  expect_refused("{\"event\":\"warning\",\"job\":1,\"stage\":\"check\",\"message\":\"a\\u0000b\"}", "\\u0000");
  /* a message of 512 bytes does not fit the 511 of the field: refused, not cut */
  char big[1024];
  memset(big, 'x', 512);
  big[512] = 0;
  snprintf(line, sizeof line, "{\"event\":\"warning\",\"job\":1,\"stage\":\"check\",\"message\":\"%s\"}", big);
  expect_refused(line, "longer than");
  /* NUL byte and newline inside the given length */
  struct wevent ev;
  char err[128];
  const char nul[] = "{\"event\":\"stage\",\"job\":1,\"stage\":\"volume\"}\0xx";
  assert_int_equal(wevent_parse(nul, sizeof nul - 1, &ev, err, sizeof err), TP_EINVAL);
  assert_int_equal(wevent_parse(nul, strlen(nul), &ev, err, sizeof err), 0); /* without the tail: valid */
  assert_int_equal(wevent_parse("{}\n{}", 5, &ev, err, sizeof err), TP_EINVAL);
  assert_int_equal(wevent_parse(NULL, 0, &ev, err, sizeof err), TP_EINVAL);
  /* an over-long line is refused before it is parsed */
  size_t n = WEVENT_LINE_MAX + 1;
  char *huge = malloc(n);
  assert_non_null(huge);
  memset(huge, ' ', n);
  memcpy(huge, nul, strlen(nul));
  assert_int_equal(wevent_parse(huge, n, &ev, err, sizeof err), TP_EINVAL);
  assert_non_null(strstr(err, "longer than"));
  free(huge);
  /* deep nesting (a stack-exhaustion attempt on the JSON parser) is refused cleanly */
  char *deep = malloc(200001);
  assert_non_null(deep);
  for (int i = 0; i < 100000; i++) deep[i] = '[';
  for (int i = 0; i < 100000; i++) deep[100000 + i] = ']';
  deep[200000] = 0;
  assert_int_equal(wevent_parse(deep, 200000, &ev, err, sizeof err), TP_EINVAL);
  assert_int_equal(wevent_parse(deep, 60000, &ev, err, sizeof err), TP_EINVAL);
  free(deep);
}

/* Every prefix of a valid result line, and random bytes: an answer, never a crash; only the whole
 * line is accepted (a prefix that happens to close the object is impossible for this line). */
static void test_no_crash(void **state)
{
  (void)state;
  const char *ok = "{\"event\":\"result\",\"job\":1,\"seconds\":1.5,\"degraded\":false,\"files\":["
                   "{\"kind\":\"mask\",\"name\":\"mask.nii.gz\",\"size\":10,\"hash\":\"0123456789abcdef0123456789abcdef\"}]}";
  struct wevent ev;
  char err[128];
  size_t n = strlen(ok);
  for (size_t i = 0; i < n; i++) assert_int_equal(wevent_parse(ok, i, &ev, err, sizeof err), TP_EINVAL);
  assert_int_equal(wevent_parse(ok, n, &ev, err, sizeof err), 0);
  assert_int_equal(ev.nfiles, 1);
  assert_int_equal(ev.files[0].size, 10);
  unsigned s = 12345;
  char buf[512];
  for (int t = 0; t < 20000; t++) {
    size_t len = (size_t)(t % 300);
    memset(buf, '}', sizeof buf);
    memcpy(buf, ok, len < n ? len : n);
    for (size_t i = 0; i < len; i++) {
      s = s * 1103515245u + 12345u;
      if ((s >> 16) % 8 == 0) buf[i] = (char)(s >> 8); /* one byte in eight replaced */
    }
    int rc = wevent_parse(buf, len, &ev, err, sizeof err);
    assert_true(rc == 0 || rc == TP_EINVAL);
  }
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(test_roundtrip),
    cmocka_unit_test(test_write_refuses),
    cmocka_unit_test(test_garbage),
    cmocka_unit_test(test_no_crash),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
