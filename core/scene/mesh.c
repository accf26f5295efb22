/* mesh.c - mesh files through Assimp's C API, flattened into world-space triangles.
 * We walk the node tree ourselves (not aiProcess_PreTransformVertices) so depth, node
 * count and work stay bounded on hostile files, and re-check every pointer and index. */
#include "mesh.h"

#include <assimp/cfileio.h>
#include <assimp/cimport.h>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <limits.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/util/path.h"
#include "mesh_guard.h"
#include "mesh_material.h"

#define DP_MESH_FLAGS \
    (aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_SortByPType | aiProcess_ValidateDataStructure)
#define DP_MESH_MAX_DEPTH 128         /* also stops a cyclic node graph */
#define DP_MESH_MAX_NODES (1u << 22)  /* stops a node DAG that is exponential when walked as a tree */
#define DP_MESH_MAX_HINT 15

/* aiGetErrorString() reads one process-wide string that every failing import
 * overwrites; imports are serialised so the message we report is our own. */
static pthread_mutex_t import_lock = PTHREAD_MUTEX_INITIALIZER;

/* An affine transform, rows of [R | t]: node transforms are affine, and doubles
 * keep deep hierarchies from drifting. */
typedef struct affine {
    double m[3][4];
} affine;

typedef struct walk {
    const struct aiScene *scene;
    dp_trilist *out;
    float alpha;
    const char *field;
    dp_error *err;
    uint64_t faces, face_budget; /* faces looked at, dropped ones included */
    uint32_t nodes;
    const dp_mesh_tex *mt;  /* NULL: no textures */
    uint32_t *mat_tex;      /* per material: its map, DP_NO_TEX, or DP_NO_TEX - 1 (not looked up yet) */
} walk;

/* out = parent * local (local's bottom row is ignored: it is 0 0 0 1 in any sane file). */
static void compose(const affine *parent, const struct aiMatrix4x4 *local, affine *out)
{
    const double l[3][4] = {{local->a1, local->a2, local->a3, local->a4},
                            {local->b1, local->b2, local->b3, local->b4},
                            {local->c1, local->c2, local->c3, local->c4}};
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 4; c++) {
            double s = parent->m[r][0] * l[0][c] + parent->m[r][1] * l[1][c] + parent->m[r][2] * l[2][c];
            out->m[r][c] = c == 3 ? s + parent->m[r][3] : s;
        }
}

/* World-space position of vertex v (an overflow becomes inf, which the list drops). */
static dp_vec3 transform(const affine *a, struct aiVector3D v)
{
    const double (*m)[4] = a->m;
    return v3((float)(m[0][0] * v.x + m[0][1] * v.y + m[0][2] * v.z + m[0][3]),
              (float)(m[1][0] * v.x + m[1][1] * v.y + m[1][2] * v.z + m[1][3]),
              (float)(m[2][0] * v.x + m[2][1] * v.y + m[2][2] * v.z + m[2][3]));
}

/* Appends the triangles of one mesh instance; other primitives are skipped. */
static dp_status push_mesh(walk *w, const struct aiMesh *mesh, const affine *world)
{
    if (!mesh->mVertices || mesh->mNumVertices == 0 || !mesh->mFaces)
        return DP_OK;
    uint32_t tex = DP_NO_TEX;
    if (w->mt && w->mt->override != DP_NO_TEX) {
        tex = w->mt->override;
        if (!mesh->mTextureCoords[0])
            return dp_fail(w->err, DP_ERR_INVALID, w->mt->field, "%s: the mesh has no texture coordinates",
                           w->mt->field);
    } else if (w->mt && w->mat_tex && mesh->mMaterialIndex < w->scene->mNumMaterials) {
        uint32_t *mt = &w->mat_tex[mesh->mMaterialIndex];
        if (*mt == DP_NO_TEX - 1) {
            dp_status st = dp_mesh_material_tex(w->scene, mesh->mMaterialIndex, w->mt, mt, w->err);
            if (st != DP_OK)
                return st;
        }
        tex = mesh->mTextureCoords[0] ? *mt : DP_NO_TEX; /* no UVs: the card is its geometry */
    }
    const struct aiVector3D *uvs = tex != DP_NO_TEX ? mesh->mTextureCoords[0] : NULL;
    for (unsigned f = 0; f < mesh->mNumFaces; f++) {
        /* Bounds work even when every face is dropped as degenerate. */
        if (++w->faces > w->face_budget)
            return dp_fail(w->err, DP_ERR_TOO_LARGE, "geometry", "scene exceeds %u triangles",
                           (unsigned)(w->face_budget / 2u));
        const struct aiFace *face = &mesh->mFaces[f];
        if (face->mNumIndices != 3 || !face->mIndices)
            continue;
        dp_vec3 p[3];
        dp_tri_uv uv = {{0, 0, 0}, {0, 0, 0}, tex};
        for (int k = 0; k < 3; k++) {
            unsigned idx = face->mIndices[k];
            if (idx >= mesh->mNumVertices)
                return dp_fail(w->err, DP_ERR_INVALID, w->field, "mesh face refers to vertex %u of %u", idx,
                               mesh->mNumVertices);
            p[k] = transform(world, mesh->mVertices[idx]);
            if (uvs) {
                uv.u[k] = uvs[idx].x;
                uv.v[k] = uvs[idx].y;
                if (!isfinite(uv.u[k]) || !isfinite(uv.v[k]) || fabsf(uv.u[k]) > 1e6f || fabsf(uv.v[k]) > 1e6f)
                    return dp_fail(w->err, DP_ERR_INVALID, w->mt->field, "%s: texture coordinate of vertex %u "
                                   "is not finite or beyond 1e6", w->mt->field, idx);
            }
        }
        dp_status st = dp_trilist_push_uv(w->out, p[0], p[1], p[2], w->alpha, &uv, w->err);
        if (st != DP_OK)
            return st;
    }
    return DP_OK;
}

/* Appends every mesh under node, each moved by its accumulated transform. */
static dp_status walk_node(walk *w, const struct aiNode *node, const affine *parent, unsigned depth)
{
    if (depth > DP_MESH_MAX_DEPTH)
        return dp_fail(w->err, DP_ERR_INVALID, w->field, "mesh node hierarchy is deeper than %d levels",
                       DP_MESH_MAX_DEPTH);
    if (++w->nodes > DP_MESH_MAX_NODES)
        return dp_fail(w->err, DP_ERR_INVALID, w->field, "mesh file has more than %u nodes", DP_MESH_MAX_NODES);
    affine world;
    compose(parent, &node->mTransformation, &world);
    const struct aiScene *s = w->scene;
    if (node->mMeshes && s->mMeshes)
        for (unsigned i = 0; i < node->mNumMeshes; i++) {
            unsigned idx = node->mMeshes[i];
            if (idx >= s->mNumMeshes || !s->mMeshes[idx])
                return dp_fail(w->err, DP_ERR_INVALID, w->field, "mesh node refers to mesh %u of %u", idx,
                               s->mNumMeshes);
            dp_status st = push_mesh(w, s->mMeshes[idx], &world);
            if (st != DP_OK)
                return st;
        }
    if (node->mChildren)
        for (unsigned i = 0; i < node->mNumChildren; i++) {
            if (!node->mChildren[i])
                continue;
            dp_status st = walk_node(w, node->mChildren[i], &world, depth + 1);
            if (st != DP_OK)
                return st;
        }
    return DP_OK;
}

/* Appends the scene's triangles to out, or restores out and fails. */
static dp_status flatten(const struct aiScene *scene, float alpha, const dp_mesh_tex *mt, dp_trilist *out,
                         const char *field, dp_error *err)
{
    uint32_t limit = (out->limit == 0 || out->limit > DP_MAX_TRIANGLES) ? DP_MAX_TRIANGLES : out->limit;
    walk w = {scene, out, alpha, field, err, 0, 2u * (uint64_t)limit, 0, mt, NULL};
    if (mt && scene->mNumMaterials) {
        if (!(w.mat_tex = malloc(scene->mNumMaterials * sizeof *w.mat_tex)))
            return dp_fail(err, DP_ERR_NOMEM, field, "out of memory for %u materials", scene->mNumMaterials);
        for (unsigned i = 0; i < scene->mNumMaterials; i++)
            w.mat_tex[i] = DP_NO_TEX - 1;
    }
    uint32_t count = out->count, degenerate = out->degenerate;
    static const affine identity = {{{1, 0, 0, 0}, {0, 1, 0, 0}, {0, 0, 1, 0}}};
    dp_status st = scene->mRootNode ? walk_node(&w, scene->mRootNode, &identity, 0) : DP_OK;
    if (st == DP_OK && out->count == count)
        st = dp_fail(err, DP_ERR_INVALID, field, "mesh file contains no triangles");
    if (st != DP_OK) {
        out->count = count; /* storage may have grown; the contents are as before */
        out->degenerate = degenerate;
    }
    free(w.mat_tex);
    return st;
}

/* mesh_assert.cpp: Assimp's failed assertions throw (a failed import) instead of aborting. */
int mesh_assert_guard(void);

/* Checks what Assimp's post-processing trusts in a freshly read scene: every
 * face has 1..2^16 indices, each naming a vertex of its mesh. Assimp 5.2's
 * steps read a face of zero indices or an index past the vertices as they
 * are (a PLY face line of garbage takes the process down with SIGBUS), so the
 * raw scene is checked first and post-processed after.
 * Returns 1, or 0 with the reason in why. */
static int raw_scene_ok(const struct aiScene *sc, char *why, size_t why_size)
{
    if (sc->mNumMeshes && !sc->mMeshes) {
        snprintf(why, why_size, "mesh table missing");
        return 0;
    }
    for (unsigned m = 0; m < sc->mNumMeshes; m++) {
        const struct aiMesh *me = sc->mMeshes[m];
        if (!me || (me->mNumVertices && !me->mVertices) || (me->mNumFaces && !me->mFaces)) {
            snprintf(why, why_size, "mesh %u is incomplete", m);
            return 0;
        }
        for (unsigned f = 0; f < me->mNumFaces; f++) {
            const struct aiFace *fc = &me->mFaces[f];
            if (fc->mNumIndices == 0 || fc->mNumIndices > 65536u || !fc->mIndices) {
                snprintf(why, why_size, "face %u of mesh %u has %u vertex indices", f, m, fc->mNumIndices);
                return 0;
            }
            for (unsigned k = 0; k < fc->mNumIndices; k++)
                if (fc->mIndices[k] >= me->mNumVertices) {
                    snprintf(why, why_size, "face %u of mesh %u names vertex %u of %u", f, m, fc->mIndices[k],
                             me->mNumVertices);
                    return 0;
                }
        }
    }
    return 1;
}

/* Imports name through io (NULL: the real file system); on failure copies Assimp's reason to why. */
static const struct aiScene *import(const char *name, struct aiFileIO *io, char *why, size_t why_size)
{
    (void)mesh_assert_guard();
    /* Points and lines are skipped in push_mesh, not removed by AI_CONFIG_PP_SBP_REMOVE, which
     * turns a lines-only file into "No meshes remaining" instead of our "contains no triangles".
     * Logging needs no property: Assimp's DefaultLogger is null until a stream is attached. */
    struct aiPropertyStore *props = aiCreatePropertyStore();
    /* A skeleton-only file must not turn into visualisation geometry that casts shadows. */
    aiSetImportPropertyInteger(props, AI_CONFIG_IMPORT_NO_SKELETON_MESHES, 1);
    pthread_mutex_lock(&import_lock);
    /* Validation at import (a failure there is released cleanly: Assimp 5.2's
     * aiApplyPostProcessing frees a scene that fails validation and then reads
     * it again), our own checks, then the steps that cannot fail. */
    const struct aiScene *scene = aiImportFileExWithProperties(name, aiProcess_ValidateDataStructure, io, props);
    if (!scene) {
        const char *e = aiGetErrorString();
        snprintf(why, why_size, "%s", e && *e ? e : "unknown error");
    } else if (!raw_scene_ok(scene, why, why_size)) {
        aiReleaseImport(scene);
        scene = NULL;
    } else if (!(scene = aiApplyPostProcessing(scene, DP_MESH_FLAGS & ~aiProcess_ValidateDataStructure))) {
        snprintf(why, why_size, "Assimp's post-processing failed");
    }
    pthread_mutex_unlock(&import_lock);
    /* Assimp quotes bytes of the file in some messages; keep ours printable ASCII. */
    for (char *c = why; !scene && *c; c++)
        if ((unsigned char)*c < 0x20 || (unsigned char)*c > 0x7e)
            *c = '?';
    aiReleasePropertyStore(props);
    return scene;
}

/* The file system Assimp sees for a mesh on disk: the mesh itself (its open
 * descriptor, under the name it was opened by) and every other file Assimp
 * asks for (OBJ mtllib, glTF buffers and images), each opened with
 * dp_path_open_beneath under the mesh's root, so a mesh can name only regular
 * files beneath its root. Assimp builds those names from the mesh's folder, so
 * they are resolved relative to it. A refused name fails the whole load (a
 * missing one is left to Assimp, which goes on without an OBJ's materials). */
typedef struct rootfs {
    const char *root, *name; /* the mesh: name, relative to root */
    int fd;
    char refused[256];       /* the first refusal, empty if none */
} rootfs;

typedef struct fdfile {
    struct aiFile file; /* first: Assimp hands back this pointer */
    int fd, own;        /* own: close on close (a secondary file) */
    uint64_t size, pos;
} fdfile;

/* Reads whole items, as fread does. */
static size_t fd_fread(struct aiFile *file, char *buf, size_t size, size_t count)
{
    fdfile *f = (fdfile *)file;
    if (size == 0 || f->pos >= f->size)
        return 0;
    size_t n = (size_t)((f->size - f->pos) / size);
    if (n > count)
        n = count;
    if (n == 0 || !mesh_pread_all(f->fd, f->pos, (unsigned char *)buf, n * size))
        return 0;
    f->pos += n * size;
    return n;
}

static size_t fd_fwrite(struct aiFile *file, const char *buf, size_t size, size_t count)
{
    (void)file, (void)buf, (void)size, (void)count;
    return 0;
}

static size_t fd_tell(struct aiFile *file) { return (size_t)((fdfile *)file)->pos; }

static size_t fd_size(struct aiFile *file) { return (size_t)((fdfile *)file)->size; }

static void fd_flush(struct aiFile *file) { (void)file; }

/* Seeks as Assimp's DefaultIOStream does (fseek semantics; not past the end). */
static enum aiReturn fd_seek(struct aiFile *file, size_t offset, enum aiOrigin origin)
{
    fdfile *f = (fdfile *)file;
    uint64_t pos;
    switch (origin) {
    case aiOrigin_SET: pos = offset; break;
    case aiOrigin_CUR: pos = offset > f->size - f->pos ? UINT64_MAX : f->pos + offset; break;
    case aiOrigin_END: pos = offset > f->size ? UINT64_MAX : f->size - offset; break;
    default: return aiReturn_FAILURE;
    }
    if (pos > f->size)
        return aiReturn_FAILURE;
    f->pos = pos;
    return aiReturn_SUCCESS;
}

/* Opens the mesh (its descriptor) or a file beneath the root; writes always fail. */
static struct aiFile *rootfs_open(struct aiFileIO *io, const char *name, const char *mode)
{
    rootfs *fs = (rootfs *)io->UserData;
    if (!name || !mode || strpbrk(mode, "wa+"))
        return NULL;
    const char *rel = name;
    while (rel[0] == '.' && rel[1] == '/')
        rel += 2;
    int fd = fs->fd, own = 0;
    if (strcmp(rel, fs->name) != 0) {
        dp_error e;
        if (dp_path_open_beneath(fs->root, rel, "file", &fd, &e) != DP_OK) {
            if (e.code == DP_ERR_INVALID && !fs->refused[0])
                snprintf(fs->refused, sizeof fs->refused, "%.200s", e.message + (strncmp(e.message, "file: ", 6) ? 0 : 6));
            return NULL;
        }
        own = 1;
    }
    struct stat sb;
    fdfile *f = fstat(fd, &sb) == 0 ? calloc(1, sizeof *f) : NULL;
    if (!f) {
        if (own)
            close(fd);
        return NULL;
    }
    f->file = (struct aiFile){fd_fread, fd_fwrite, fd_tell, fd_size, fd_seek, fd_flush, NULL};
    f->fd = fd;
    f->own = own;
    f->size = (uint64_t)sb.st_size;
    return &f->file;
}

static void rootfs_close(struct aiFileIO *io, struct aiFile *file)
{
    (void)io;
    fdfile *f = (fdfile *)file;
    if (f->own)
        close(f->fd);
    free(f);
}

/* Loads rel beneath root; see mesh.h. */
dp_status dp_mesh_load_at(const char *root, const char *rel, float alpha, dp_trilist *out, const char *field,
                          dp_error *err)
{
    return dp_mesh_load_tex_at(root, rel, alpha, NULL, out, field, err);
}

/* Loads rel beneath root with its alpha textures; see mesh.h. */
dp_status dp_mesh_load_tex_at(const char *root, const char *rel, float alpha, const dp_mesh_tex *mt, dp_trilist *out,
                              const char *field, dp_error *err)
{
    if (!isfinite(alpha))
        return dp_fail(err, DP_ERR_INTERNAL, field, "mesh opacity is not finite");
    if (!rel || !*rel)
        return dp_fail(err, DP_ERR_INVALID, field, "mesh path is empty");
    while (rel[0] == '.' && rel[1] == '/')
        rel += 2;
    int fd;
    dp_error oe;
    dp_status st = dp_path_open_beneath(root, rel, field, &fd, &oe);
    const char *reason = st != DP_OK ? dp_error_reason(&oe, field) : "";
    if (st == DP_ERR_IO)
        return dp_fail(err, DP_ERR_IO, field, "cannot read mesh file '%s': %s", rel, reason);
    if (st != DP_OK)
        return dp_fail(err, st, field, "mesh file refused: %s", reason);
    /* Tell "cannot read" from "cannot parse": Assimp reports both alike. */
    struct stat sb;
    unsigned char probe;
    if (fstat(fd, &sb) != 0 || (sb.st_size > 0 && pread(fd, &probe, 1, 0) != 1)) {
        int e = errno;
        close(fd);
        return dp_fail(err, DP_ERR_IO, field, "cannot read mesh file '%s': %s", rel, strerror(e));
    }
    char why[300];
    uint64_t size = (uint64_t)sb.st_size;
    if (mesh_guard_fd(fd, size, why, sizeof why)) {
        close(fd);
        return dp_fail(err, DP_ERR_INVALID, field, "cannot parse mesh file '%s': %s", rel, why);
    }
    rootfs fs = {root && root[0] ? root : ".", rel, fd, ""};
    struct aiFileIO io = {rootfs_open, rootfs_close, (aiUserData)(void *)&fs};
    const struct aiScene *scene = import(rel, &io, why, sizeof why);
    close(fd);
    if (fs.refused[0]) {
        if (scene)
            aiReleaseImport(scene);
        return dp_fail(err, DP_ERR_INVALID, field, "mesh file '%s' names a file that is refused: %s", rel,
                       fs.refused);
    }
    if (!scene)
        return dp_fail(err, DP_ERR_INVALID, field, "cannot parse mesh file '%s': %s", rel, why);
    dp_mesh_tex local;
    char dir[PATH_MAX];
    if (mt) { /* the mesh's folder, relative to root, for the paths its materials name */
        local = *mt;
        const char *slash = strrchr(rel, '/');
        size_t n = slash ? (size_t)(slash - rel) + 1 : 0;
        snprintf(dir, sizeof dir, "%.*s", (int)(n < sizeof dir ? n : 0), rel);
        local.root = root;
        local.mesh_dir = dir;
        mt = &local;
    }
    st = flatten(scene, alpha, mt, out, field, err);
    aiReleaseImport(scene);
    return st;
}

/* Loads the file at path, its other files confined to its folder; see mesh.h. */
dp_status dp_mesh_load(const char *path, float alpha, dp_trilist *out, const char *field, dp_error *err)
{
    return dp_mesh_load_tex(path, alpha, NULL, out, field, err);
}

/* dp_mesh_load with textures; see mesh.h. */
dp_status dp_mesh_load_tex(const char *path, float alpha, dp_mesh_tex *mt, dp_trilist *out, const char *field,
                           dp_error *err)
{
    if (!path || !*path)
        return dp_fail(err, DP_ERR_INVALID, field, "mesh path is empty");
    char real[PATH_MAX];
    if (!realpath(path, real))
        return dp_fail(err, DP_ERR_IO, field, "cannot read mesh file '%s': %s", path, strerror(errno));
    char *slash = strrchr(real, '/');
    *slash = '\0';
    return dp_mesh_load_tex_at(real[0] ? real : "/", slash + 1, alpha, mt, out, field, err);
}

/* A read-only file system holding exactly one file: the buffer. Assimp's own
 * memory import falls back to the real file system for any other name, so an
 * uploaded OBJ or glTF could pull in files of the server (mtllib, buffer uri). */
typedef struct memfs {
    const char *name;
    const unsigned char *data;
    size_t size;
} memfs;

typedef struct memfile {
    struct aiFile file; /* first: Assimp hands back this pointer */
    const memfs *fs;
    size_t pos;
} memfile;

/* Reads whole items, as fread does. */
static size_t mem_read(struct aiFile *file, char *buf, size_t size, size_t count)
{
    memfile *m = (memfile *)file;
    if (size == 0)
        return 0;
    size_t n = (m->fs->size - m->pos) / size;
    if (n > count)
        n = count;
    if (n > 0) { /* data may be NULL for an empty buffer */
        memcpy(buf, m->fs->data + m->pos, n * size);
        m->pos += n * size;
    }
    return n;
}

/* Writes nothing: the buffer is the caller's and read-only. */
static size_t mem_write(struct aiFile *file, const char *buf, size_t size, size_t count)
{
    (void)file, (void)buf, (void)size, (void)count;
    return 0;
}

/* Current position. */
static size_t mem_tell(struct aiFile *file) { return ((memfile *)file)->pos; }

/* Buffer size. */
static size_t mem_size(struct aiFile *file) { return ((memfile *)file)->fs->size; }

/* Nothing buffered to flush. */
static void mem_flush(struct aiFile *file) { (void)file; }

/* Seeks as Assimp's MemoryIOStream does: for aiOrigin_END the offset counts back from the end. */
static enum aiReturn mem_seek(struct aiFile *file, size_t offset, enum aiOrigin origin)
{
    memfile *m = (memfile *)file;
    size_t size = m->fs->size, pos;
    switch (origin) {
    case aiOrigin_SET: pos = offset; break;
    case aiOrigin_CUR: pos = offset > size - m->pos ? SIZE_MAX : m->pos + offset; break;
    case aiOrigin_END: pos = offset > size ? SIZE_MAX : size - offset; break;
    default: return aiReturn_FAILURE;
    }
    if (pos > size)
        return aiReturn_FAILURE;
    m->pos = pos;
    return aiReturn_SUCCESS;
}

/* Opens the one file for reading; any other name or a write mode fails. */
static struct aiFile *mem_open(struct aiFileIO *io, const char *name, const char *mode)
{
    const memfs *fs = (const memfs *)io->UserData;
    if (!name || strcmp(name, fs->name) != 0 || !mode || strpbrk(mode, "wa+"))
        return NULL;
    memfile *m = calloc(1, sizeof *m);
    if (!m)
        return NULL;
    m->file = (struct aiFile){mem_read, mem_write, mem_tell, mem_size, mem_seek, mem_flush, NULL};
    m->fs = fs;
    return &m->file;
}

/* Frees a file from mem_open. */
static void mem_close(struct aiFileIO *io, struct aiFile *file)
{
    (void)io;
    free(file);
}

/* Loads from bytes in memory; see mesh.h. */
dp_status dp_mesh_load_memory(const void *data, size_t size, const char *hint, float alpha, dp_trilist *out,
                              const char *field, dp_error *err)
{
    if (!isfinite(alpha))
        return dp_fail(err, DP_ERR_INTERNAL, field, "mesh opacity is not finite");
    if (!data && size > 0)
        return dp_fail(err, DP_ERR_INVALID, field, "mesh data is missing");
    /* The hint becomes a file name extension: keep it to a plain word. */
    size_t n = hint ? strlen(hint) : 0;
    static const char word[] = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789";
    if (n == 0 || n > DP_MESH_MAX_HINT || strspn(hint, word) != n)
        return dp_fail(err, DP_ERR_INVALID, field, "mesh format hint must be a short extension such as \"obj\"");
    char why[200];
    if (mesh_guard_memory(data, size, why, sizeof why))
        return dp_fail(err, DP_ERR_INVALID, field, "cannot parse %s mesh data: %s", hint, why);
    char name[32];
    snprintf(name, sizeof name, "dapple-upload.%s", hint);
    memfs fs = {name, data, data ? size : 0};
    struct aiFileIO io = {mem_open, mem_close, (aiUserData)(void *)&fs};
    const struct aiScene *scene = import(name, &io, why, sizeof why);
    if (!scene)
        return dp_fail(err, DP_ERR_INVALID, field, "cannot parse %s mesh data: %s", hint, why);
    dp_status st = flatten(scene, alpha, NULL, out, field, err);
    aiReleaseImport(scene);
    return st;
}
