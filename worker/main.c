/* tetrapacs-worker: one process per job, and the same binary offline from the command line.
 * main() only dispatches to a subcommand; each lives in its own cmd_*.c. */
#include <stdio.h>
#include <string.h>

#include "cmd.h"
#include "tp_err.h"
#include "version.h"

static const struct {
  const char *name;
  int (*run)(int argc, char **argv);
  const char *summary;
} commands[] = {
  {"volume", cmd_volume, "DICOM series -> NIfTI volume (geometry, HU, preprocessing)"},
  {"segment", cmd_segment, "volume -> uint8 label mask (LBF level set and baselines)"},
  {"aom", cmd_aom, "overlap (AOM/Dice, eq. 26) of two label images through their geometries"},
  {"mesh", cmd_mesh, "label mask -> constrained Delaunay tetrahedral mesh (VTU)"},
  {"tetra", cmd_tetra, "closed surface (OFF) -> constrained Delaunay tetrahedral mesh (VTU)"},
  {"meshinfo", cmd_meshinfo, "VTU -> counts, volume, quality histograms, validity checks"},
  {"run", cmd_run, "one job of tetrapacsd: JOB.json -> mask, mesh, report; event lines on stdout"},
};

static void usage(FILE *f)
{
  fprintf(f, "usage: tetrapacs-worker COMMAND [OPTIONS] ARGS...   (COMMAND --help for its options)\n"
             "       tetrapacs-worker --version | --help\n\n");
  for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
    fprintf(f, "  %-9s %s\n", commands[i].name, commands[i].summary);
}

int main(int argc, char **argv)
{
  if (argc < 2 || !strcmp(argv[1], "--help") || !strcmp(argv[1], "-h")) {
    usage(argc < 2 ? stderr : stdout);
    return argc < 2 ? tp_err_exit(TP_EINVAL) : 0;
  }
  if (!strcmp(argv[1], "--version") || !strcmp(argv[1], "-V")) {
    printf("tetrapacs-worker %s\n", TP_VERSION);
    return 0;
  }
  for (size_t i = 0; i < sizeof commands / sizeof commands[0]; i++)
    if (!strcmp(argv[1], commands[i].name)) return commands[i].run(argc - 1, argv + 1);
  fprintf(stderr, "tetrapacs-worker: unknown command '%s'\n", argv[1]);
  usage(stderr);
  return tp_err_exit(TP_EINVAL);
}
