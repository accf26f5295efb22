/* compare_main.c - dapple-compare, the program `dapple compare` and `dapple
 * assemble` run (main.c's run_helper): the one that links OpenImageIO, through
 * core's dp_image_read and dp_image_write. Also usable alone:
 * dapple-compare [--json] [--quiet] A B [--max-rmse X], dapple-compare assemble -o OUT TILE... */
#include <string.h>

#include "dapple.h"

int main(int argc, char **argv)
{
    dpc_opts o = {.server = DPC_DEFAULT_SERVER, .timeout_s = DPC_DEFAULT_TIMEOUT_S};
    if (argc > 1 && !strcmp(argv[1], "assemble"))
        return dpc_cmd_assemble(&o, argc - 1, argv + 1); /* "assemble" stands as its argv[0] */
    return dpc_cmd_compare(&o, argc, argv);
}
