/* compare_main.c - dapple-compare, the program `dapple compare` runs (main.c's
 * run_compare): the one that links OpenImageIO, through core's dp_image_read.
 * Also usable alone: dapple-compare [--json] [--quiet] A B [--max-rmse X]. */
#include "dapple.h"

int main(int argc, char **argv)
{
    dpc_opts o = {.server = DPC_DEFAULT_SERVER, .timeout_s = DPC_DEFAULT_TIMEOUT_S};
    return dpc_cmd_compare(&o, argc, argv);
}
