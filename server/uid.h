/* uid: validation of DICOM UIDs before they are used as index keys or as file names.
 * The rule (the project's contract): 1 to 64 characters, digits and dots only, not starting
 * or ending with a dot, no empty component (".."). Leading zeros are tolerated: real devices
 * send them and they are harmless in a path. A UID that passes can never form "..", "/" or an
 * absolute path, which is what keeps DATA/dicom/<study>/<series>/<sop>.dcm inside DATA. */
#ifndef UID_H
#define UID_H

#include <stddef.h>

#define UID_MAX_LEN 64

/* 0 if s is a valid UID; TP_EMISSING if s is NULL or empty; TP_EUID otherwise. */
int uid_check(const char *s);
/* 1 if valid, 0 otherwise (uid_check(s) == 0). */
int uid_valid(const char *s);
/* Short reason why s is invalid ("empty", "too long", "invalid character", ...); "valid" if it is. */
const char *uid_reason(const char *s);

#endif
