/* tp_err: the project's error codes (one table, proto/errors.def) and their messages.
 * Functions across tetrapacs return 0 on success or a negative TP_E* code; detail that a
 * code cannot carry goes in a caller-supplied message buffer. */
#ifndef TP_ERR_H
#define TP_ERR_H

#include <stddef.h>

#include "tp_err_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

enum tp_err {
  TP_OK = 0,
#define X(name, code, exit, msg) TP_E##name = (code),
  TP_ERR_MAP(X)
#undef X
};

/* Static string for a code (never NULL; unknown codes give "unknown error"). */
const char *tp_strerror(int code);
/* Short symbolic name, e.g. "TP_EUID" (never NULL). */
const char *tp_errname(int code);
/* Worker exit status for a code: 0 for 0, the table's status otherwise, 1 for unknown codes. */
int tp_err_exit(int code);
/* Inverse of tp_err_exit for a worker's exit status; TP_EINTERNAL for unknown statuses. */
int tp_err_from_exit(int status);
/* 1 if a job that failed with this code may succeed when run again (out of memory, I/O, a
 * time-out, the disk or the index busy or full, an internal error, an unknown code); 0 for the
 * input errors that fail the same way every time (a bad series, an empty segmentation, a seed
 * outside the organ, an invalid job). The worker pool retries only the first kind. */
int tp_err_retryable(int code);
/* The one way to fail with detail: formats the message into err (when err and errlen are
 * non-zero) and returns code, so that `return tp_fail(err, errlen, TP_EX, "...", ...)` is one line. */
int tp_fail(char *err, size_t errlen, int code, const char *fmt, ...) __attribute__((format(printf, 4, 5)));

#ifdef __cplusplus
}
#endif

#endif
