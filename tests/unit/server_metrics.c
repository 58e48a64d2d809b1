/* Unit tests for server/metrics.c: the text exposition 0.0.4 (every line a comment or a sample
 * of the right form, # HELP then # TYPE once per family before its samples, families without
 * labels shown at 0, presets shown at 0), counter and gauge values, histogram buckets (upper
 * bounds inclusive, cumulative, +Inf equal to _count, _sum), label escaping and cutting at a
 * UTF-8 boundary, the method folding of the HTTP families, a full family counting its dropped
 * updates, and exact totals from threads that increment and create series at the same time. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

#include "metrics.h"

#include <math.h>
#include <pthread.h>
#include <regex.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static char *render(void)
{
  char *t = NULL;
  size_t n = 0;
  assert_int_equal(metrics_render(&t, &n), 0);
  assert_non_null(t);
  assert_int_equal(strlen(t), n);
  return t;
}

/* The value of the sample whose name and labels are exactly `key` ("name{a=\"b\"}" or "name"), or
 * NAN if there is none. */
static double sample(const char *text, const char *key)
{
  size_t k = strlen(key);
  for (const char *p = text; p && *p; p = strchr(p, '\n') ? strchr(p, '\n') + 1 : NULL)
    if (strncmp(p, key, k) == 0 && p[k] == ' ') return strtod(p + k + 1, NULL);
  return NAN;
}

static int count_lines_with(const char *text, const char *needle)
{
  int n = 0;
  for (const char *p = text; (p = strstr(p, needle)); p += strlen(needle)) n++;
  return n;
}

static void format_lines(void **state)
{
  (void)state;
  metrics_reset();
  metrics_instance("stored");
  metrics_instance("stored");
  metrics_instance("refused");
  metrics_assoc_opened();
  metrics_assoc_opened();
  metrics_assoc_closed();
  metrics_assoc_rejected("called_ae");
  metrics_set(METRICS_JOBS, 7, "queued", NULL, NULL);
  metrics_set(METRICS_JOBS, 3, "queued", NULL, NULL);
  metrics_http("GET", "/api/v1/health", 200, 0.002);
  char *t = render();
  assert_true(t[strlen(t) - 1] == '\n');

  /* every line: a HELP or TYPE comment, or `name{labels} value` with a metric name */
  regex_t help, type, smp;
  assert_int_equal(regcomp(&help, "^# HELP [a-zA-Z_:][a-zA-Z0-9_:]* [^\n]+$", REG_EXTENDED | REG_NEWLINE), 0);
  assert_int_equal(regcomp(&type, "^# TYPE [a-zA-Z_:][a-zA-Z0-9_:]* (counter|gauge|histogram)$", REG_EXTENDED), 0);
  assert_int_equal(regcomp(&smp,
                           "^[a-zA-Z_:][a-zA-Z0-9_:]*(\\{[a-zA-Z_][a-zA-Z0-9_]*=\"([^\"\\\\]|\\\\.)*\""
                           "(,[a-zA-Z_][a-zA-Z0-9_]*=\"([^\"\\\\]|\\\\.)*\")*\\})? (-?[0-9.e+-]+|\\+Inf)$",
                           REG_EXTENDED), 0);
  char *copy = strdup(t), *save = NULL;
  char family[128] = "";
  int helps = 0, types = 0, samples = 0, seen_type = 0;
  for (char *line = strtok_r(copy, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
    if (strncmp(line, "# HELP ", 7) == 0) {
      assert_int_equal(regexec(&help, line, 0, NULL, 0), 0);
      sscanf(line + 7, "%127s", family);
      helps++;
      seen_type = 0;
    } else if (strncmp(line, "# TYPE ", 7) == 0) {
      assert_int_equal(regexec(&type, line, 0, NULL, 0), 0);
      assert_memory_equal(line + 7, family, strlen(family));  /* TYPE follows its HELP */
      types++;
      seen_type = 1;
    } else {
      if (regexec(&smp, line, 0, NULL, 0) != 0) fail_msg("not a sample line: %s", line);
      assert_true(seen_type);
      assert_memory_equal(line, family, strlen(family));  /* samples of the family just announced */
      samples++;
    }
  }
  free(copy);
  regfree(&help);
  regfree(&type);
  regfree(&smp);
  assert_int_equal(helps, METRICS_NFAMILIES);
  assert_int_equal(types, METRICS_NFAMILIES);
  assert_true(samples > 20);
  /* each family announced once */
  assert_int_equal(count_lines_with(t, "# TYPE tetrapacs_instances_stored_total counter\n"), 1);
  assert_int_equal(count_lines_with(t, "# TYPE tetrapacs_store_seconds histogram\n"), 1);

  assert_true(sample(t, "tetrapacs_instances_stored_total{outcome=\"stored\"}") == 2);
  assert_true(sample(t, "tetrapacs_instances_stored_total{outcome=\"refused\"}") == 1);
  assert_true(sample(t, "tetrapacs_instances_stored_total{outcome=\"duplicate\"}") == 0);  /* preset */
  assert_true(sample(t, "tetrapacs_associations_active") == 1);
  assert_true(sample(t, "tetrapacs_associations_total") == 2);
  assert_true(sample(t, "tetrapacs_associations_rejected_total{reason=\"called_ae\"}") == 1);
  assert_true(sample(t, "tetrapacs_jobs{state=\"queued\"}") == 3);
  assert_true(sample(t, "tetrapacs_metrics_dropped_total") == 0);
  assert_true(sample(t, "tetrapacs_results_served_total{kind=\"mesh\",outcome=\"queued\"}") == 0);
  assert_true(sample(t, "tetrapacs_http_requests_total{method=\"GET\",route=\"/api/v1/health\",status=\"200\"}") == 1);
  /* a histogram without observations is there too, at 0 */
  assert_true(sample(t, "tetrapacs_store_seconds_count") == 0);
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"+Inf\"}") == 0);
  free(t);
}

static void histogram_buckets(void **state)
{
  (void)state;
  metrics_reset();
  metrics_store_seconds(0.0005);
  metrics_store_seconds(0.001);  /* on a bound: counted in it (le is inclusive) */
  metrics_store_seconds(0.003);
  metrics_store_seconds(20);     /* above every bound: +Inf only */
  metrics_store_seconds(NAN);    /* ignored */
  char *t = render();
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"0.001\"}") == 2);
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"0.0025\"}") == 2);
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"0.005\"}") == 3);
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"10\"}") == 3);
  assert_true(sample(t, "tetrapacs_store_seconds_bucket{le=\"+Inf\"}") == 4);
  assert_true(sample(t, "tetrapacs_store_seconds_count") == 4);
  assert_true(fabs(sample(t, "tetrapacs_store_seconds_sum") - 20.0045) < 1e-9);
  /* buckets never decrease, in the order of their bounds, +Inf last */
  const char *p = strstr(t, "tetrapacs_store_seconds_bucket");
  double last = -1;
  int n = 0;
  while (p && strncmp(p, "tetrapacs_store_seconds_bucket", 30) == 0) {
    double v = strtod(strchr(p, ' ') + 1, NULL);
    assert_true(v >= last);
    last = v;
    n++;
    const char *nl = strchr(p, '\n');
    if (strstr(p, "le=\"+Inf\"") && strstr(p, "le=\"+Inf\"") < nl) assert_true(strncmp(nl + 1, "tetrapacs_store_seconds_sum ", 28) == 0);
    p = nl + 1;
  }
  assert_int_equal(n, 14);  /* 13 bounds and +Inf */
  /* a labelled histogram puts le after its labels */
  metrics_job_seconds("ct-bone", "done", 42);
  free(t);
  t = render();
  assert_true(sample(t, "tetrapacs_job_seconds_bucket{profile=\"ct-bone\",outcome=\"done\",le=\"30\"}") == 0);
  assert_true(sample(t, "tetrapacs_job_seconds_bucket{profile=\"ct-bone\",outcome=\"done\",le=\"60\"}") == 1);
  assert_true(sample(t, "tetrapacs_job_seconds_count{profile=\"ct-bone\",outcome=\"done\"}") == 1);
  assert_true(sample(t, "tetrapacs_job_seconds_sum{profile=\"ct-bone\",outcome=\"done\"}") == 42);
  free(t);
}

static void labels_escaped_and_cut(void **state)
{
  (void)state;
  metrics_reset();
  metrics_job_seconds("a\"b\\c\nd", "done", 1.5);
  char *t = render();
  assert_true(sample(t, "tetrapacs_job_seconds_count{profile=\"a\\\"b\\\\c\\nd\",outcome=\"done\"}") == 1);
  free(t);

  char buf[16];
  assert_int_equal(metrics_escape("x\"y", buf, sizeof buf), 4);
  assert_string_equal(buf, "x\\\"y");
  /* cut: never half an escape, never half a UTF-8 sequence */
  assert_int_equal(metrics_escape("abcdefghijklmn\"", buf, sizeof buf), 14);
  assert_string_equal(buf, "abcdefghijklmn");
  assert_int_equal(metrics_escape("abcdefghijklmn\xc3\xa9", buf, sizeof buf), 14);
  assert_string_equal(buf, "abcdefghijklmn");
  assert_int_equal(metrics_escape("abcdefghijkl\xe2\x82\xac", buf, sizeof buf), 15);  /* fits whole */
  assert_string_equal(buf, "abcdefghijkl\xe2\x82\xac");

  /* a long value is kept to METRICS_VALUE_MAX - 1 bytes, at a character boundary, and the same
   * long value finds the same series */
  char longv[300];
  memset(longv, 'a', sizeof longv);
  longv[METRICS_VALUE_MAX - 2] = '\xc3';  /* a two-byte character across the cut */
  longv[METRICS_VALUE_MAX - 1] = '\xa9';
  longv[sizeof longv - 1] = 0;
  metrics_assoc_rejected(longv);
  metrics_assoc_rejected(longv);
  t = render();
  char key[400];
  snprintf(key, sizeof key, "tetrapacs_associations_rejected_total{reason=\"%.*s\"}", METRICS_VALUE_MAX - 2, longv);
  assert_true(sample(t, key) == 2);
  free(t);
}

static void methods_folded_and_family_full(void **state)
{
  (void)state;
  metrics_reset();
  metrics_http("FOO", "other", 404, 0.001);
  metrics_http("BAR", "other", 404, 0.001);
  char *t = render();
  assert_true(sample(t, "tetrapacs_http_requests_total{method=\"other\",route=\"other\",status=\"404\"}") == 2);
  assert_null(strstr(t, "FOO"));
  free(t);
  /* more label sets than a family holds: the rest dropped and counted */
  char v[32];
  for (int i = 0; i < METRICS_SERIES_MAX + 44; i++) {
    snprintf(v, sizeof v, "reason-%d", i);
    metrics_assoc_rejected(v);
  }
  t = render();
  assert_true(sample(t, "tetrapacs_metrics_dropped_total") == 44);
  snprintf(v, sizeof v, "reason-%d", METRICS_SERIES_MAX - 1);
  char key[128];
  snprintf(key, sizeof key, "tetrapacs_associations_rejected_total{reason=\"%s\"}", v);
  assert_true(sample(t, key) == 1);
  snprintf(key, sizeof key, "tetrapacs_associations_rejected_total{reason=\"reason-%d\"}", METRICS_SERIES_MAX);
  assert_true(isnan(sample(t, key)));
  free(t);
}

#define THREADS 8
#define PER_THREAD 100000

static void *hammer(void *arg)
{
  int id = (int)(intptr_t)arg;
  static const char *const routes[] = {"/a", "/b", "/c", "/d"};
  for (int i = 0; i < PER_THREAD; i++) {
    /* each thread walks the routes from its own start: new series are created by several at once */
    metrics_http("GET", routes[(i + id) % 4], 200, 0.003);
    metrics_instance("stored");
    metrics_assoc_opened();
    metrics_assoc_closed();
  }
  return NULL;
}

static void concurrent_increments(void **state)
{
  (void)state;
  metrics_reset();
  pthread_t th[THREADS];
  for (int i = 0; i < THREADS; i++) assert_int_equal(pthread_create(&th[i], NULL, hammer, (void *)(intptr_t)i), 0);
  /* scrapes while they run: the buckets of a series never exceed its own +Inf */
  for (int k = 0; k < 20; k++) {
    char *t = render();
    double inf = sample(t, "tetrapacs_http_request_seconds_bucket{method=\"GET\",route=\"/a\",le=\"+Inf\"}");
    double cnt = sample(t, "tetrapacs_http_request_seconds_count{method=\"GET\",route=\"/a\"}");
    if (!isnan(inf)) assert_true(inf == cnt);
    free(t);
  }
  for (int i = 0; i < THREADS; i++) pthread_join(th[i], NULL);
  char *t = render();
  const double each = THREADS * PER_THREAD / 4.0;
  assert_true(sample(t, "tetrapacs_http_requests_total{method=\"GET\",route=\"/a\",status=\"200\"}") == each);
  assert_true(sample(t, "tetrapacs_http_requests_total{method=\"GET\",route=\"/d\",status=\"200\"}") == each);
  assert_int_equal(count_lines_with(t, "tetrapacs_http_requests_total{"), 4);  /* one series per route, no twins */
  assert_true(sample(t, "tetrapacs_http_request_seconds_bucket{method=\"GET\",route=\"/b\",le=\"0.005\"}") == each);
  assert_true(sample(t, "tetrapacs_http_request_seconds_bucket{method=\"GET\",route=\"/b\",le=\"0.0025\"}") == 0);
  assert_true(fabs(sample(t, "tetrapacs_http_request_seconds_sum{method=\"GET\",route=\"/c\"}") - each * 0.003) < 1e-6);
  assert_true(sample(t, "tetrapacs_instances_stored_total{outcome=\"stored\"}") == THREADS * PER_THREAD);
  assert_true(sample(t, "tetrapacs_associations_total") == THREADS * PER_THREAD);
  assert_true(sample(t, "tetrapacs_associations_active") == 0);
  free(t);
}

int main(void)
{
  const struct CMUnitTest tests[] = {
    cmocka_unit_test(format_lines),
    cmocka_unit_test(histogram_buckets),
    cmocka_unit_test(labels_escaped_and_cut),
    cmocka_unit_test(methods_folded_and_family_full),
    cmocka_unit_test(concurrent_increments),
  };
  return cmocka_run_group_tests(tests, NULL, NULL);
}
