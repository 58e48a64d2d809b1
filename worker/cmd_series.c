/* cmd_series: `--series UID` of volume and segment. When the inputs hold several series, the
 * loader (series.c) refuses them and lists each (UID, modality, ImageType, files); this picks the
 * files of the one the user names, so that the loader then sees one series. Directories are
 * walked as the loader walks them (recursively, directory symlinks not followed, hidden names and
 * DICOMDIR skipped); each file's header is read (dcm.h, no pixels) for its SeriesInstanceUID. The
 * headers are read twice, here and by the loader: the cost of keeping selection out of series.c's
 * interface, a fraction of the decoding. */
#include <dirent.h>
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "cmd.h"
#include "dcm.h"
#include "tp_err.h"

struct pick {
  const char *uid;
  char **v;        /* matching files, owned */
  int n, cap;
  int seen;        /* DICOM files read */
  char other[4][68]; /* a few other UIDs met, for the message */
  int nother;
};

static int add(struct pick *p, const char *path)
{
  if (p->n == p->cap) {
    int cap = p->cap ? 2 * p->cap : 64;
    char **v = realloc(p->v, (size_t)cap * sizeof *v);
    if (!v) return TP_ENOMEM;
    p->v = v;
    p->cap = cap;
  }
  if (!(p->v[p->n] = strdup(path))) return TP_ENOMEM;
  p->n++;
  return 0;
}

static int one_file(struct pick *p, const char *path)
{
  struct dcm_file h;
  char why[256];
  memset(&h, 0, sizeof h);
  int rc = dcm_read_file(path, DCM_READ_HEADER, &h, why, sizeof why);
  if (!rc) {
    p->seen++;
    if (!strcmp(h.series_uid, p->uid)) rc = add(p, path);
    else {
      int known = 0;
      for (int i = 0; i < p->nother; i++) known |= !strcmp(p->other[i], h.series_uid);
      if (!known && p->nother < 4) snprintf(p->other[p->nother++], sizeof p->other[0], "%s", h.series_uid);
    }
  } else rc = rc == TP_ENOMEM ? rc : 0; /* not DICOM or unreadable: the loader says so if it is picked */
  dcm_file_free(&h);
  return rc;
}

static int walk(struct pick *p, const char *dir, int depth, char *err, size_t errlen)
{
  DIR *d = opendir(dir);
  if (!d) return tp_fail(err, errlen, errno == ENOENT ? TP_ENOENT : TP_EIO, "%s: %s", dir, strerror(errno));
  int rc = 0;
  struct dirent *e;
  while (!rc && (e = readdir(d))) {
    if (e->d_name[0] == '.' || !strcmp(e->d_name, "DICOMDIR")) continue;
    size_t n = strlen(dir) + strlen(e->d_name) + 2;
    char *full = malloc(n);
    if (!full) {
      rc = TP_ENOMEM;
      break;
    }
    snprintf(full, n, "%s/%s", dir, e->d_name);
    struct stat st;
    if (lstat(full, &st) == 0 && S_ISDIR(st.st_mode)) {
      if (depth < 32) rc = walk(p, full, depth + 1, err, errlen);
    } else if (stat(full, &st) == 0 && S_ISREG(st.st_mode)) rc = one_file(p, full);
    free(full);
  }
  closedir(d);
  return rc;
}

void cmd_series_free(char **files, int n)
{
  for (int i = 0; i < n; i++) free(files[i]);
  free(files);
}

int cmd_series_pick(const char *const *inputs, int ninputs, const char *uid, char ***files, int *nfiles, char *err,
                    size_t errlen)
{
  struct pick p = {.uid = uid};
  int rc = 0;
  *files = NULL;
  *nfiles = 0;
  for (int i = 0; i < ninputs && !rc; i++) {
    struct stat st;
    if (stat(inputs[i], &st)) rc = tp_fail(err, errlen, TP_ENOENT, "%s: %s", inputs[i], strerror(errno));
    else if (S_ISDIR(st.st_mode)) rc = walk(&p, inputs[i], 0, err, errlen);
    else rc = one_file(&p, inputs[i]);
  }
  if (rc == TP_ENOMEM) tp_fail(err, errlen, rc, "out of memory");
  if (!rc && !p.n) {
    char others[300] = "";
    size_t k = 0;
    for (int i = 0; i < p.nother && k + 70 < sizeof others; i++)
      k += (size_t)snprintf(others + k, sizeof others - k, "%s%s", i ? ", " : "", p.other[i][0] ? p.other[i] : "(none)");
    rc = tp_fail(err, errlen, TP_ESERIES, "--series %s: no file of that series in the input (%d DICOM files%s%s%s)",
                 uid, p.seen, p.nother ? "; series met: " : "", others, p.nother == 4 ? ", ..." : "");
  }
  if (rc) {
    cmd_series_free(p.v, p.n);
    return rc;
  }
  *files = p.v;
  *nfiles = p.n;
  return 0;
}
