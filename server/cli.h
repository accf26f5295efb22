/* cli.h - the subcommands of the one `dappled` binary. */
#ifndef SRV_CLI_H
#define SRV_CLI_H

/* `dappled render SCENE.json -o OUT [flags]`: renders locally, prints statistics
 * as one JSON line. Returns the process exit status (0 ok, 1 runtime error, 2 usage). */
int srv_cmd_render(int argc, char **argv);

/* `dappled serve [flags]`: the HTTP server of API.md, in the foreground until SIGTERM/SIGINT.
 * Returns the process exit status (0 after a graceful shutdown, 1 runtime error, 2 usage). */
int srv_cmd_serve(int argc, char **argv);

#endif
