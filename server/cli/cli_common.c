/* cli_common.c - what the subcommands share: loading a scene (JSON, "default",
 * or a prefiltered .dapple file), the prefilter build flags, and the message for
 * a flag getopt_long refused. */
#include <errno.h>
#include <getopt.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/dapple.h"
#include "cli.h"

int srv_load_scene(const char *cmd, const char *path, dp_scene **out, int *prepared)
{
    dp_error err;
    dp_error_clear(&err);
    *prepared = 0;
    dp_scene *s = NULL;
    if (!strcmp(path, "default")) {
        s = dp_scene_parse(dp_default_scene_json, strlen(dp_default_scene_json), NULL, &err);
    } else {
        FILE *f = fopen(path, "rb");
        char magic[8] = {0};
        size_t n = f ? fread(magic, 1, sizeof magic, f) : 0;
        if (f)
            fclose(f);
        if (dp_scenefile_sniff(magic, n)) {
            s = dp_scenefile_read(path, NULL, &err);
            *prepared = s != NULL;
        } else {
            s = dp_scene_load_file(path, &err);
        }
    }
    if (!s) {
        fprintf(stderr, "dappled %s: %s%s%s\n", cmd, err.field[0] ? err.field : "", err.field[0] ? ": " : "",
                err.message);
        return err.code == DP_ERR_IO ? 1 : 2;
    }
    *out = s;
    return 0;
}

int srv_opt_fail(const char *cmd, int c, char **argv)
{
    /* getopt_long has just stepped past the offending word, which may carry
     * "=VALUE"; an unknown short flag is also in optopt. */
    const char *word = optind > 0 ? argv[optind - 1] : "";
    if (c == '?' && optopt && strncmp(word, "--", 2) != 0)
        fprintf(stderr, "dappled %s: -%c: unknown flag\n", cmd, optopt);
    else
        fprintf(stderr, "dappled %s: %.*s: %s\n", cmd, (int)strcspn(word, "="), word,
                c == ':'              ? "needs a value"
                : strchr(word, '=') ? "unknown flag, or one that takes no value"
                                      : "unknown flag");
    return 2;
}

int srv_parse_long(const char *s, long lo, long hi, long *out)
{
    char *end;
    errno = 0;
    long v = strtol(s, &end, 10);
    if (errno || end == s || *end || v < lo || v > hi)
        return -1;
    *out = v;
    return 0;
}

int srv_build_flag(const char *cmd, dp_prefilter_params *pp, const char *flag, const char *value)
{
    pf_build_params *bp = &pp->build;
    long v;
    if (!strcmp(flag, "--basis")) {
        if ((bp->basis = pf_basis_from_name(value)) < 0)
            goto bad;
        snprintf(pp->basis, sizeof pp->basis, "%s", value);
    } else if (!strcmp(flag, "--classify")) {
        if (!strcmp(value, "auto"))
            bp->classify = PF_CLASSIFY_AUTO;
        else if (!strcmp(value, "translucent"))
            bp->classify = PF_CLASSIFY_TRANSLUCENT;
        else if (!strcmp(value, "opaque"))
            bp->classify = PF_CLASSIFY_OPAQUE;
        else
            goto bad;
        snprintf(pp->classify, sizeof pp->classify, "%s", value);
    } else if (!strcmp(flag, "--pf-method")) {
        if ((bp->method = pf_method_from_name(value)) < 0)
            goto bad;
    } else if (!strcmp(flag, "--hc")) {
        if (srv_parse_long(value, 0, PF_MAX_HC, &v))
            goto bad;
        bp->hc = (int)v;
    } else if (!strcmp(flag, "--pf-samples")) {
        if (srv_parse_long(value, 1, PF_MAX_SAMPLES, &v))
            goto bad;
        bp->samples = (int)v;
    } else {
        return 0;
    }
    return 1;
bad:
    fprintf(stderr, "dappled %s: prefilter.%s: invalid value \"%s\" (see --help)\n", cmd,
            !strcmp(flag, "--pf-method") ? "method" : !strcmp(flag, "--pf-samples") ? "samples" : flag + 2, value);
    return -1;
}
