/* log: one line per event on stderr (see log.h). The line is formatted into a stack buffer
 * and written with one write(2) call, which the kernel does not interleave with other
 * threads' writes to the same pipe or file for lines of this size. */
#include "log.h"

#include "tp_err.h"

#include <stdarg.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <strings.h>
#include <time.h>
#include <unistd.h>

static atomic_int min_level = LOGL_INFO;

static const char *const names[] = {"debug", "info", "warn", "error"};
static const char *const upper[] = {"DEBUG", "INFO", "WARN", "ERROR"};

void log_set_level(enum log_level level) { atomic_store(&min_level, (int)level); }

int log_enabled(enum log_level level) { return (int)level >= atomic_load(&min_level); }

int log_parse_level(const char *name, enum log_level *out)
{
  for (int i = 0; i < 4; i++)
    if (name && strcasecmp(name, names[i]) == 0) { *out = (enum log_level)i; return 0; }
  return TP_EINVAL;
}

const char *log_level_name(enum log_level level)
{
  return (level >= LOGL_DEBUG && level <= LOGL_ERROR) ? names[level] : "info";
}

void log_msg(enum log_level level, const char *component, const char *fmt, ...)
{
  if (!log_enabled(level)) return;
  char line[2048];
  struct timespec ts;
  struct tm tm;
  clock_gettime(CLOCK_REALTIME, &ts);
  gmtime_r(&ts.tv_sec, &tm);
  int n = snprintf(line, sizeof line, "%04d-%02d-%02dT%02d:%02d:%02d.%03ldZ %s %s: ",
                   tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min,
                   tm.tm_sec, ts.tv_nsec / 1000000L,
                   upper[(level >= LOGL_DEBUG && level <= LOGL_ERROR) ? level : 1],
                   component ? component : "-");
  if (n < 0) return;
  va_list ap;
  va_start(ap, fmt);
  int m = vsnprintf(line + n, sizeof line - (size_t)n - 1, fmt, ap);
  va_end(ap);
  size_t len = (size_t)n + (m < 0 ? 0 : (size_t)m);
  if (len > sizeof line - 2) len = sizeof line - 2;
  /* one event, one line: no embedded newlines from the message */
  for (size_t i = (size_t)n; i < len; i++)
    if (line[i] == '\n' || line[i] == '\r') line[i] = ' ';
  line[len++] = '\n';
  ssize_t w = write(STDERR_FILENO, line, len);
  (void)w;
}
