/* cli.h - the subcommands of the one `dappled` binary and what they share. */
#ifndef SRV_CLI_H
#define SRV_CLI_H

#include "core/dapple.h"

/* `dappled render SCENE.json -o OUT [flags]`: renders locally, prints statistics
 * as one JSON line. Returns the process exit status (0 ok, 1 runtime error, 2 usage). */
int srv_cmd_render(int argc, char **argv);

/* `dappled serve [flags]`: the HTTP server of API.md, in the foreground until SIGTERM/SIGINT.
 * Returns the process exit status (0 after a graceful shutdown, 1 runtime error, 2 usage). */
int srv_cmd_serve(int argc, char **argv);

/* `dappled prefilter SCENE.json -o FILE.dapple`: writes the prefiltered scene file.
 * Returns the process exit status. */
int srv_cmd_prefilter(int argc, char **argv);

/* Loads a scene for a subcommand: "default", a prefiltered .dapple file (then
 * *prepared = 1) or a JSON description. Prints the error naming the field and
 * returns the exit status (1 I/O, 2 bad input), or 0 with *out set. */
int srv_load_scene(const char *cmd, const char *path, dp_scene **out, int *prepared);

/* Applies one prefilter build flag (--basis --classify --pf-method --hc
 * --pf-samples) to pp. Returns 1 if applied, 0 if flag is not one of them, -1
 * (message printed) on a bad value. */
int srv_build_flag(const char *cmd, dp_prefilter_params *pp, const char *flag, const char *value);

/* Prints why getopt_long refused a flag (c is '?' for an unknown flag, ':' for a
 * missing value; the optstring must start with ':' and opterr be 0), as
 * "dappled CMD: FLAG: unknown flag". Returns 2, the usage exit status. */
int srv_opt_fail(const char *cmd, int c, char **argv);

/* Parses a whole-string decimal integer in [lo, hi] into *out (flag values of
 * every subcommand). Returns 0, or -1 with *out unchanged. */
int srv_parse_long(const char *s, long lo, long hi, long *out);

#endif
