/* bench_main.c - dapple_bench: `sweep`, `scale`, `latency`, `planner` and `report` subcommands (bench.h). */
#include "bench.h"

#include <string.h>

/* Dispatches to a subcommand; returns its exit status (2 on a usage error). */
int main(int argc, char **argv)
{
    if (argc >= 2 && !strcmp(argv[1], "sweep"))
        return bh_cmd_sweep(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "scale"))
        return bh_cmd_scale(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "latency"))
        return bh_cmd_latency(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "planner"))
        return bh_cmd_planner(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "report"))
        return bh_cmd_report(argc - 2, argv + 2);
    if (argc >= 2 && !strcmp(argv[1], "embree")) {
        printf("%s\n", bh_embree_version());
        return bh_embree_available() ? 0 : 1;
    }
    fprintf(stderr, "usage: dapple_bench sweep|scale|latency|planner|report|embree [flags]   (tests/bench/run.sh drives it)\n");
    return 2;
}
