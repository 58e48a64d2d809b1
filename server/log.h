/* log: the server's one logging module. Every event is one line on stderr:
 *   2026-12-13T10:00:00.123Z INFO scp: message key=value ...
 * (UTC time with milliseconds, level, component, message). Lines are written with a single
 * write(2) so that lines from concurrent threads never interleave. Thread-safe. */
#ifndef LOG_H
#define LOG_H

enum log_level { LOGL_DEBUG = 0, LOGL_INFO = 1, LOGL_WARN = 2, LOGL_ERROR = 3 };

/* Lines below this level are dropped (default LOGL_INFO). */
void log_set_level(enum log_level level);
/* 1 if a line at this level would be written. */
int log_enabled(enum log_level level);
/* "debug" | "info" | "warn" | "error" -> level; 0 on success, TP_EINVAL otherwise. */
int log_parse_level(const char *name, enum log_level *out);
/* Lower-case name of a level (static string). */
const char *log_level_name(enum log_level level);

/* One line: component is a short word ("scp", "idx", "http", "main"); fmt is the message
 * followed by key=value pairs. A trailing newline is added. */
void log_msg(enum log_level level, const char *component, const char *fmt, ...)
  __attribute__((format(printf, 3, 4)));

#define log_debug(comp, ...) do { if (log_enabled(LOGL_DEBUG)) log_msg(LOGL_DEBUG, comp, __VA_ARGS__); } while (0)
#define log_info(comp, ...)  log_msg(LOGL_INFO, comp, __VA_ARGS__)
#define log_warn(comp, ...)  log_msg(LOGL_WARN, comp, __VA_ARGS__)
#define log_error(comp, ...) log_msg(LOGL_ERROR, comp, __VA_ARGS__)

#endif
