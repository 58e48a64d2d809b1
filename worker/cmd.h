/* cmd: the worker's subcommands. Each parses its arguments with the one option parser (cli.h),
 * calls the engine modules, prints one JSON result object on stdout and returns the process exit
 * status (tp_err_exit() of the error, 0 on success). */
#ifndef CMD_H
#define CMD_H

#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>

#include "tp_err.h"

int cmd_volume(int argc, char **argv);   /* cmd_volume.c: DICOM series -> NIfTI volume */
int cmd_segment(int argc, char **argv);  /* cmd_segment.c: volume -> label mask */
int cmd_aom(int argc, char **argv);      /* cmd_segment.c: overlap of two label images (eq. 26) */
int cmd_mesh(int argc, char **argv);     /* cmd_mesh.c: mask -> tetrahedral mesh (VTU) */
int cmd_tetra(int argc, char **argv);    /* cmd_tetra.c: closed surface (OFF) -> tetrahedral mesh */
int cmd_meshinfo(int argc, char **argv); /* cmd_mesh.c: VTU -> counts, quality, validity */
int cmd_run(int argc, char **argv);      /* cmd_run.c: one job of the server (JOB.json) */

/* cmd_series.c (--series UID of volume and segment): the DICOM files under inputs (directories
 * walked) whose SeriesInstanceUID is uid, into *files (caller frees: cmd_series_free). Returns 0,
 * TP_ESERIES when none (err names the series met), TP_ENOENT, TP_EIO or TP_ENOMEM. */
int cmd_series_pick(const char *const *inputs, int ninputs, const char *uid, char ***files, int *nfiles, char *err,
                    size_t errlen);
void cmd_series_free(char **files, int n);

/* The one way a command prints its result: j as one JSON line on stdout, then deleted (j NULL:
 * out of memory while building it). Returns 0, or TP_ENOMEM after saying so on stderr as
 * "tetrapacs-worker NAME: ...". */
static inline int cmd_print_json(const char *name, cJSON *j)
{
  char *txt = j ? cJSON_PrintUnformatted(j) : NULL;
  cJSON_Delete(j);
  if (!txt) {
    fprintf(stderr, "tetrapacs-worker %s: %s\n", name, tp_strerror(TP_ENOMEM));
    return TP_ENOMEM;
  }
  printf("%s\n", txt);
  free(txt);
  return 0;
}

#endif
