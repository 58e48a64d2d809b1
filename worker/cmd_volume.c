/* cmd_volume: placeholder until its module lands; the owner replaces this file. */
#include <stdio.h>
#include "cmd.h"
#include "tp_err.h"
int cmd_volume(int argc, char **argv) { (void)argc; (void)argv; fprintf(stderr, "tetrapacs-worker volume: not built yet\n"); return tp_err_exit(TP_ENOTSUP); }
