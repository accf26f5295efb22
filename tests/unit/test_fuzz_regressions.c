/* test_fuzz_regressions.c - every input the fuzzers ever broke something with
 * (tests/fuzz/regressions/TARGET/) and every seed (tests/fuzz/corpus/TARGET/)
 * is replayed through the same entry the fuzzer calls (tests/fuzz/fz_entry.c),
 * each in its own process, so the gcc build checks them on every `make test`. */
#include <dirent.h>
#include <fcntl.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include "../../api/api.h"
#include "core/scene/mesh.h"
#include "../fuzz/fz_entry.h"
#include "helpers.h"
#include "test.h"

#define MAX_INPUT_BYTES (1u << 20)
/* Far above any replay's time (tens of milliseconds; seconds under ASan), far
 * below a hang's: a replay that never returns fails its test instead of stopping
 * the suite. */
#define REPLAY_TIMEOUT_S 60

/* Runs fn on the file's bytes in a child killed after timeout_s seconds. Returns
 * 0 if it returned, else the wait status (a signal from abort(), a crash, or
 * SIGALRM for the timeout); -1 if unreadable or larger than MAX_INPUT_BYTES. */
static int replay_file(fz_fn fn, const char *path, unsigned timeout_s)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return -1;
    unsigned char *buf = malloc(MAX_INPUT_BYTES + 1);
    size_t n = buf ? fread(buf, 1, MAX_INPUT_BYTES + 1, f) : 0;
    fclose(f);
    if (!buf || n > MAX_INPUT_BYTES) {
        free(buf);
        return -1;
    }
    fflush(stdout);
    fflush(stderr);
    pid_t pid = fork();
    if (pid == 0) {
        alarm(timeout_s);
        /* The exact size, in a buffer of its own: ASan sees reads past the end. */
        unsigned char *exact = malloc(n ? n : 1);
        memcpy(exact, buf, n);
        fn(exact, n);
        free(exact);
        free(buf);
        fz_cleanup();
        _exit(0);
    }
    free(buf);
    int status = 0;
    if (pid < 0 || waitpid(pid, &status, 0) < 0)
        return -1;
    return WIFEXITED(status) && WEXITSTATUS(status) == 0 ? 0 : (status ? status : -1);
}

#define MAX_FILES 1024
#define MAX_NAME 256

/* strcmp for qsort over the name table. */
static int by_name(const void *a, const void *b) { return strcmp(a, b); }

/* Replays every file of tests/fuzz/<kind>/<target> in name order; returns the
 * count replayed (-1 when a file breaks, with the test failed and the file named). */
static int replay_dir(const char *kind, const char *target)
{
    char rel[128], dir[4096];
    snprintf(rel, sizeof rel, "../fuzz/%s/%s", kind, target);
    snprintf(dir, sizeof dir, "%s", h_data(rel));
    fz_fn fn = fz_target(target);
    if (!fn) {
        t_fail(__FILE__, __LINE__, "no fuzz entry named %s", target);
        return -1;
    }
    DIR *d = opendir(dir);
    if (!d)
        return 0; /* a target without regressions yet */
    /* Names first, then the directory closed: the forked replays must not inherit it. */
    char(*names)[MAX_NAME] = malloc(MAX_FILES * sizeof *names);
    int n = 0;
    int skipped = 0; /* files past MAX_FILES or with names past MAX_NAME */
    for (struct dirent *e; names && (e = readdir(d));) {
        if (e->d_name[0] == '.')
            continue;
        if (n < MAX_FILES && strlen(e->d_name) < MAX_NAME)
            snprintf(names[n++], MAX_NAME, "%s", e->d_name);
        else
            skipped++;
    }
    closedir(d);
    if (!names) {
        t_fail(__FILE__, __LINE__, "out of memory");
        return -1;
    }
    if (skipped) {
        t_fail(__FILE__, __LINE__, "%s/%s: %d files past the %d-file or %d-byte-name limits would not be replayed",
               kind, target, skipped, MAX_FILES, MAX_NAME - 1);
        free(names);
        return -1;
    }
    qsort(names, (size_t)n, sizeof *names, by_name);
    for (int i = 0; i < n; i++) {
        char path[8192];
        snprintf(path, sizeof path, "%s/%s", dir, names[i]);
        int st = replay_file(fn, path, REPLAY_TIMEOUT_S);
        if (st != 0) {
            t_fail(__FILE__, __LINE__, "%s/%s/%s: %s %d", kind, target, names[i],
                   st < 0                                     ? "unreadable or too large to replay"
                   : WIFSIGNALED(st) && WTERMSIG(st) == SIGALRM ? "timed out, seconds:"
                   : WIFSIGNALED(st)                          ? "killed by signal"
                                                              : "exit status",
                   st < 0 ? 0 : WIFSIGNALED(st) ? (WTERMSIG(st) == SIGALRM ? REPLAY_TIMEOUT_S : WTERMSIG(st))
                                                : WEXITSTATUS(st));
            free(names);
            return -1;
        }
    }
    free(names);
    return n;
}

/* Replays a target's regressions and seeds; the seeds must exist. */
static void replay_target(const char *target)
{
    int r = replay_dir("regressions", target);
    if (r < 0)
        return;
    int c = replay_dir("corpus", target);
    if (c < 0)
        return;
    CHECK_MSG(c > 0, "no seed corpus for fuzz target %s", target);
}

TEST(fuzz_inputs_of_scene_parser_replay_without_crash_or_broken_invariant) { replay_target("scene"); }

TEST(fuzz_inputs_of_render_request_parsers_replay_without_crash_or_broken_invariant)
{
    replay_target("render_request");
}

TEST(fuzz_inputs_of_mesh_loader_replay_without_crash_or_broken_invariant) { replay_target("mesh"); }

TEST(fuzz_inputs_of_scene_file_reader_replay_without_crash_or_broken_invariant) { replay_target("scenefile"); }

/* An entry that never returns, standing in for a replay that hangs. */
static int hang_forever(const uint8_t *data, size_t size)
{
    (void)data;
    (void)size;
    for (;;)
        pause();
    return 0;
}

TEST(fuzz_replay_that_hangs_fails_at_its_timeout)
{
    const char *path = h_tmpfile(".bin", "x");
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    int st = replay_file(hang_forever, path, 1);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    unlink(path);
    double secs = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    CHECK_MSG(st > 0 && WIFSIGNALED(st) && WTERMSIG(st) == SIGALRM, "status %d", st);
    CHECK_MSG(secs >= 0.9 && secs < 10.0, "took %.2f s", secs);
}

/* The mesh fuzzer's crashes in Assimp 5.2's PLY reader: a header without
 * end_header (SEGV, or a hang for this text one) and a header declaring more
 * elements than the file has bytes (a 28 GB allocation). A file on disk is
 * screened too, whatever its name (Assimp sniffs the "ply" magic); a sound
 * header still loads. */
TEST(ply_file_with_unterminated_or_oversized_header_is_refused_before_assimp)
{
    const char *bad[] = {"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n",
                         "ply\nformat ascii 1.0\nelement vertex 2222222224\nproperty float x\nend_header\n0\n",
                         /* a name of digits: Assimp takes it for the count */
                         "ply\nformat ascii 1.0\nelement 2222222224vertex 3\nproperty float x\nend_header\n0\n1\n2\n"};
    const char *why[] = {"end_header", "declares 2222222224 elements", "declares 2222222227 elements"};
    const char *paths[] = {h_tmpfile(".ply", bad[0]), h_tmpfile(".txt", bad[0]), h_tmpfile(".ply", bad[1]),
                           h_tmpfile(".ply", bad[2])};
    for (int i = 0; i < 4; i++) {
        dp_trilist l;
        dp_trilist_init(&l);
        dp_error err;
        dp_status st = dp_mesh_load(paths[i], 1.0f, &l, "mesh", &err);
        unlink(paths[i]);
        CHECK_MSG(st == DP_ERR_INVALID && strstr(err.message, why[i < 2 ? 0 : i - 1]) && l.count == 0, "%s",
                  err.message);
        dp_trilist_free(&l);
    }
    const char *good = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                       "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                       "  end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    const char *path = h_tmpfile(".ply", good);
    dp_trilist l;
    dp_trilist_init(&l);
    dp_error err;
    dp_status st = dp_mesh_load(path, 1.0f, &l, "mesh", &err);
    unlink(path);
    CHECK_MSG(st == DP_OK && l.count == 1, "%s", err.message);
    dp_trilist_free(&l);
}

/* The mesh fuzzer's out-of-memory in Assimp 5.2's binary glTF reader: a chunk
 * length is allocated before it is read, so 600 bytes declaring a 1.9 GB chunk
 * took the process's memory. A GLB whose declared lengths pass its size is
 * refused first, from memory and from a file; lengths that fit reach Assimp. */
TEST(binary_gltf_with_chunks_past_its_end_is_refused_before_assimp)
{
    /* header: magic, version 2, total length; chunk: length, type "JSON" */
    unsigned char glb[40] = {'g', 'l', 'T', 'F', 2, 0, 0, 0, 40, 0, 0, 0, 0x74, 0x65, 0x72, 0x72, 'J', 'S', 'O', 'N'};
    memset(glb + 20, ' ', 20);
    dp_trilist l;
    dp_trilist_init(&l);
    dp_error err;
    dp_status st = dp_mesh_load_memory(glb, sizeof glb, "glb", 1.0f, &l, "mesh", &err);
    CHECK_MSG(st == DP_ERR_INVALID && strstr(err.message, "past the file's end") && l.count == 0, "%s", err.message);
    glb[8] = 200; /* total length past the buffer */
    st = dp_mesh_load_memory(glb, sizeof glb, "glb", 1.0f, &l, "mesh", &err);
    CHECK_MSG(st == DP_ERR_INVALID && strstr(err.message, "declares 200 bytes in 40"), "%s", err.message);
    char path[] = "/tmp/dapple-glb-XXXXXX";
    int fd = mkstemp(path);
    glb[8] = 40;
    CHECK(fd >= 0 && write(fd, glb, sizeof glb) == (ssize_t)sizeof glb && close(fd) == 0);
    st = dp_mesh_load(path, 1.0f, &l, "mesh", &err);
    CHECK_MSG(st == DP_ERR_INVALID && strstr(err.message, "past the file's end"), "%s", err.message);
    /* A chunk that fits (20 bytes of blank JSON) passes the screen; Assimp refuses its content. */
    glb[12] = 20;
    glb[13] = glb[14] = glb[15] = 0;
    CHECK((fd = open(path, O_WRONLY | O_TRUNC)) >= 0 && write(fd, glb, sizeof glb) == (ssize_t)sizeof glb &&
          close(fd) == 0);
    st = dp_mesh_load(path, 1.0f, &l, "mesh", &err);
    unlink(path);
    CHECK_MSG(st == DP_ERR_INVALID && !strstr(err.message, "declares") && l.count == 0, "%s", err.message);
    dp_trilist_free(&l);
}

/* Unknown keys are refused before duplicates are looked for: the other order is
 * quadratic, minutes for a 1 MB body whose camera holds 100k distinct keys. */
TEST(render_request_camera_of_many_keys_is_refused_in_linear_time)
{
    enum { KEYS = 50000 };
    size_t cap = (size_t)KEYS * 16 + 64, n = 0;
    char *body = malloc(cap);
    CHECK(body);
    n += (size_t)snprintf(body + n, cap - n, "{\"camera\":{");
    for (int i = 0; i < KEYS; i++)
        n += (size_t)snprintf(body + n, cap - n, "%s\"k%d\":0", i ? "," : "", i);
    n += (size_t)snprintf(body + n, cap - n, "}}");
    dp_scene *s = h_scene("{\"geometry\":[{\"procedural\":\"ground\",\"size\":2}]}");
    dp_error err;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    cJSON *root = api_parse_json_body(body, n, &err);
    CHECK(root);
    api_render_req req;
    dp_status st = api_render_parse(root, s, &req, &err);
    clock_gettime(CLOCK_MONOTONIC, &t1);
    double secs = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    CHECK(st == DP_ERR_INVALID && strcmp(err.field, "camera.k0") == 0);
    CHECK_MSG(secs < 5.0, "refusing took %.2f s", secs);
    cJSON_Delete(root);
    dp_scene_free(s);
    free(body);
}
