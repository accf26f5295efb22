/* test_path.c - dp_path_open_beneath: the one way a confined file is opened
 * (mesh files and every file a mesh names), and dp_mesh_load_at's use of it
 * for the files an OBJ or glTF names. */
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/scene/mesh.h"
#include "core/util/path.h"
#include "test.h"

/* A scratch tree: root/{a.txt, sub/b.txt, in -> sub/b.txt, abs -> ROOT/a.txt, out -> ../outside.txt,
 * fifo, dir/}, and outside.txt beside root. Writes root's path to root[n]. */
static int make_tree(char *base, size_t bn, char *root, size_t rn)
{
    snprintf(base, bn, "/tmp/dapple-path-XXXXXX");
    if (!mkdtemp(base))
        return -1;
    snprintf(root, rn, "%s/root", base);
    char p[PATH_MAX], q[PATH_MAX];
    int ok = mkdir(root, 0755) == 0;
    snprintf(p, sizeof p, "%s/sub", root);
    ok = ok && mkdir(p, 0755) == 0;
    snprintf(p, sizeof p, "%s/dir", root);
    ok = ok && mkdir(p, 0755) == 0;
    const char *files[] = {"root/a.txt", "root/sub/b.txt", "outside.txt"};
    for (int i = 0; i < 3 && ok; i++) {
        snprintf(p, sizeof p, "%s/%s", base, files[i]);
        FILE *f = fopen(p, "w");
        ok = f && fputs("x\n", f) >= 0 && fclose(f) == 0;
    }
    snprintf(p, sizeof p, "%s/in", root);
    ok = ok && symlink("sub/b.txt", p) == 0;
    snprintf(p, sizeof p, "%s/abs", root);
    snprintf(q, sizeof q, "%s/a.txt", root);
    ok = ok && symlink(q, p) == 0;
    snprintf(p, sizeof p, "%s/out", root);
    ok = ok && symlink("../outside.txt", p) == 0;
    snprintf(p, sizeof p, "%s/fifo", root);
    ok = ok && mkfifo(p, 0644) == 0;
    return ok ? 0 : -1;
}

static void remove_tree(const char *base)
{
    char cmd[PATH_MAX + 16];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", base);
    if (system(cmd) != 0)
        fprintf(stderr, "could not remove %s\n", base);
}

TEST(open_beneath_refuses_escapes_fifos_and_directories_and_opens_the_rest)
{
    char base[64], root[128];
    CHECK(make_tree(base, sizeof base, root, sizeof root) == 0);
    struct { const char *rel; dp_status want; const char *why; } cases[] = {
        {"a.txt", DP_OK, NULL},
        {"sub/b.txt", DP_OK, NULL},
        {"./sub/b.txt", DP_OK, NULL},
        {"in", DP_OK, NULL},          /* a symlink that stays inside */
        {"abs", DP_OK, NULL},         /* an absolute symlink whose target is inside: RESOLVE_BENEATH refuses it, the walk takes it */
        {"out", DP_ERR_INVALID, "leaves the scene root"},
        {"../outside.txt", DP_ERR_INVALID, "'..' is not allowed"},
        {"sub/../a.txt", DP_ERR_INVALID, "'..' is not allowed"},
        {"/etc/passwd", DP_ERR_INVALID, "absolute"},
        {"", DP_ERR_INVALID, "empty"},
        {"fifo", DP_ERR_INVALID, "not a regular file"}, /* and it must not block */
        {"dir", DP_ERR_INVALID, "not a regular file"},
        {"missing.txt", DP_ERR_IO, "No such file"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        int fd = -2;
        dp_error err;
        dp_error_clear(&err);
        dp_status st = dp_path_open_beneath(root, cases[i].rel, "mesh", &fd, &err);
        CHECK_MSG(st == cases[i].want, "%s: status %d (%s)", cases[i].rel, st, err.message);
        if (st == DP_OK) {
            char c;
            CHECK_MSG(fd >= 0 && read(fd, &c, 1) == 1 && c == 'x', "%s", cases[i].rel);
            close(fd);
        } else {
            CHECK_MSG(fd == -1 && strstr(err.message, cases[i].why) && !strcmp(err.field, "mesh"), "%s: %s",
                      cases[i].rel, err.message);
            CHECK_MSG(!strstr(err.message, base), "the message shows the root: %s", err.message);
        }
    }
    remove_tree(base);
}

TEST(mesh_files_named_by_a_mesh_are_confined_beneath_its_root)
{
    char base[64], root[128], p[PATH_MAX];
    CHECK(make_tree(base, sizeof base, root, sizeof root) == 0);
    const char *objs[][2] = {
        {"ok.obj", "sub/m.mtl"},
        {"dotdot.obj", "../outside.txt"},
        {"link.obj", "out"},
        {"fifo.obj", "fifo"},
        {"missing.obj", "none.mtl"},
    };
    snprintf(p, sizeof p, "%s/sub/m.mtl", root);
    FILE *m = fopen(p, "w");
    CHECK(m && fputs("newmtl leaf\nKd 0.2 0.6 0.1\nd 0.85\n", m) >= 0 && fclose(m) == 0);
    for (int i = 0; i < 5; i++) {
        snprintf(p, sizeof p, "%s/%s", root, objs[i][0]);
        FILE *f = fopen(p, "w");
        CHECK(f && fprintf(f, "mtllib %s\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", objs[i][1]) > 0 && fclose(f) == 0);
    }
    for (int i = 0; i < 5; i++) {
        dp_trilist l;
        dp_trilist_init(&l);
        dp_error err;
        dp_error_clear(&err);
        dp_status st = dp_mesh_load_at(root, objs[i][0], 1.0f, &l, "geometry[0].mesh", &err);
        int refused = i >= 1 && i <= 3;
        CHECK_MSG(refused ? st == DP_ERR_INVALID && strstr(err.message, "refused") && l.count == 0
                          : st == DP_OK && l.count == 1,
                  "%s: %d %s", objs[i][0], st, err.message);
        dp_trilist_free(&l);
    }
    /* The command line's loader: the same confinement, to the mesh's own folder. */
    snprintf(p, sizeof p, "%s/dotdot.obj", root);
    dp_trilist l;
    dp_trilist_init(&l);
    dp_error err;
    CHECK(dp_mesh_load(p, 1.0f, &l, "mesh", &err) == DP_ERR_INVALID && strstr(err.message, "refused"));
    snprintf(p, sizeof p, "%s/fifo", root);
    CHECK(dp_mesh_load(p, 1.0f, &l, "mesh", &err) == DP_ERR_INVALID && strstr(err.message, "not a regular file"));
    dp_trilist_free(&l);
    remove_tree(base);
}
