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
