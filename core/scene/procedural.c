/* procedural.c - tree, grass, hair, ground and blob generators.
 *
 * The foliage generators make many small separate pieces (the aggregate
 * geometry prefiltering is for); `blob` makes one closed, connected, watertight
 * mesh (the case that breaks the independence assumption). All randomness comes
 * from the item's seed, so the same item always gives the same triangles. */
#include "procedural.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/util/jsonutil.h"
#include "core/util/sampling.h"

#define PI_F 3.14159265358979323846f
#define GEN_MAX_COUNT (16 * 1024 * 1024) /* pieces per item; the triangle limit still applies */

#define TRY(x) DP_TRY(x)

/* Refuses an item that would push `tris` more triangles than a budget of twice
 * the list's limit, counting what the list took and dropped so far: degenerate
 * triangles are dropped without counting against the limit, so without this a
 * 90-byte item (hair of 16M strands of 256 segments of width 1e-30) ran for
 * minutes (found reviewing the fuzz target's work caps). Same budget as mesh.c's. */
static dp_status check_budget(const dp_trilist *out, uint64_t tris, const char *pf, dp_error *err)
{
    uint32_t limit = (out->limit == 0 || out->limit > DP_MAX_TRIANGLES) ? DP_MAX_TRIANGLES : out->limit;
    uint64_t done = (uint64_t)out->count + out->degenerate;
    if (done + tris > 2u * (uint64_t)limit)
        return dp_fail(err, DP_ERR_TOO_LARGE, pf, "%s would generate %llu triangles; the scene limit is %u", pf,
                       (unsigned long long)tris, (unsigned)limit);
    return DP_OK;
}

static float rng_range(dp_rng *r, float lo, float hi) { return lo + (hi - lo) * dp_rng_float(r); }

static dp_vec3 rng_unit(dp_rng *r)
{
    float z = rng_range(r, -1.0f, 1.0f), phi = rng_range(r, 0.0f, 2.0f * PI_F);
    float s = sqrtf(fmaxf(0.0f, 1.0f - z * z));
    return v3(s * cosf(phi), s * sinf(phi), z);
}

/* Uniform point in the ellipsoid with centre c and radii e (rejection sampling). */
static dp_vec3 rng_in_ellipsoid(dp_rng *r, dp_vec3 c, dp_vec3 e)
{
    for (;;) {
        dp_vec3 p = v3(rng_range(r, -1, 1), rng_range(r, -1, 1), rng_range(r, -1, 1));
        if (v3_dot(p, p) <= 1.0f)
            return v3_add(c, v3_hadamard(p, e));
    }
}

/* An open tube of `sides` sides from a (radius ra) to b (radius rb). */
static dp_status tube(dp_trilist *out, dp_vec3 a, dp_vec3 b, float ra, float rb, int sides, float alpha,
                      dp_error *err)
{
    dp_vec3 axis = v3_norm(v3_sub(b, a)), t, s;
    v3_basis(axis, &t, &s);
    for (int i = 0; i < sides; i++) {
        float a0 = 2.0f * PI_F * (float)i / (float)sides, a1 = 2.0f * PI_F * (float)(i + 1) / (float)sides;
        dp_vec3 d0 = v3_add(v3_mul(t, cosf(a0)), v3_mul(s, sinf(a0)));
        dp_vec3 d1 = v3_add(v3_mul(t, cosf(a1)), v3_mul(s, sinf(a1)));
        TRY(dp_trilist_push_quad(out, v3_add(a, v3_mul(d0, ra)), v3_add(a, v3_mul(d1, ra)),
                                 v3_add(b, v3_mul(d1, rb)), v3_add(b, v3_mul(d0, rb)), alpha, err));
    }
    return DP_OK;
}

static const char *const TREE_KEYS[] = {"procedural", "transform", "seed", "opacity", "leaves", "height",
                                        "leaf_size", "canopy_radius", "branches", "wood_opacity", "leaf_layers",
                                        "layer_gap", NULL};

/* A trunk, branches reaching into an ellipsoidal canopy, and N separate square
 * leaves of random orientation in it. The default leaf size keeps the canopy's
 * optical depth the same for any leaf count (total leaf area is constant).
 * "leaf_layers": L > 1 stacks L parallel copies of each leaf `layer_gap` x its
 * size apart along its normal (stacked cards, curled leaflets: triangles that
 * overlap in every direction, which the independence estimate darkens). */
static dp_status gen_tree(const cJSON *it, const char *pf, dp_trilist *out, dp_error *err)
{
    double opacity, height, leaf_size, canopy, wood, gap;
    int64_t leaves, seed, branches, layers;
    TRY(dp_json_check_keys(it, TREE_KEYS, pf, err));
    TRY(dp_json_int(it, "leaves", 20000, 1, GEN_MAX_COUNT, &leaves, pf, err));
    TRY(dp_json_int(it, "seed", 1, 0, INT64_C(1) << 53, &seed, pf, err));
    TRY(dp_json_num(it, "opacity", 0.85, 0.0, 1.0, &opacity, pf, err));
    TRY(dp_json_num(it, "height", 4.0, 1e-30, 1e30, &height, pf, err));
    TRY(dp_json_num(it, "canopy_radius", 0.35 * height, 1e-30, 1e30, &canopy, pf, err));
    TRY(dp_json_num(it, "leaf_size", 0.0, 0.0, 1e30, &leaf_size, pf, err));
    TRY(dp_json_int(it, "branches", 7, 0, 64, &branches, pf, err));
    TRY(dp_json_num(it, "wood_opacity", 1.0, 0.0, 1.0, &wood, pf, err));
    TRY(dp_json_int(it, "leaf_layers", 1, 1, 8, &layers, pf, err));
    TRY(dp_json_num(it, "layer_gap", 0.05, 0.0, 10.0, &gap, pf, err));
    TRY(check_budget(out, 2u * (uint64_t)leaves * (uint64_t)layers + 16u + 60u * (uint64_t)branches, pf, err));
    dp_rng r = dp_rng_make((uint64_t)seed, 0x7472656575ull, 0);
    float h = (float)height, R = (float)canopy;
    dp_vec3 cc = v3(0, 0.68f * h, 0), ce = v3(R, 0.8f * R, R);
    if (leaf_size <= 0.0) {
        /* Optical depth ~ N s^2 R / V (random orientation halves the projected area,
         * a diameter doubles the path); 3 gives a dense but not solid canopy. */
        double vol = 4.0 / 3.0 * 3.14159265358979 * ce.x * ce.y * ce.z;
        leaf_size = sqrt(3.0 * vol / ((double)leaves * R));
    }
    float r0 = 0.035f * h, s = (float)leaf_size;
    dp_vec3 top = v3(0, 0.5f * h, 0);
    TRY(tube(out, v3(0, 0, 0), top, r0, 0.7f * r0, 8, (float)wood, err));
    for (int64_t b = 0; b < branches; b++) {
        dp_vec3 end = rng_in_ellipsoid(&r, cc, v3_mul(ce, 0.75f));
        if (end.y < top.y)
            end.y = top.y + 0.1f * h;
        TRY(tube(out, top, end, 0.5f * r0, 0.15f * r0, 6, (float)wood, err));
        dp_vec3 mid = v3_mul(v3_add(top, end), 0.5f);
        for (int k = 0; k < 3; k++) {
            dp_vec3 twig = rng_in_ellipsoid(&r, cc, v3_mul(ce, 0.9f));
            TRY(tube(out, mid, twig, 0.25f * r0, 0.08f * r0, 4, (float)wood, err));
        }
    }
    for (int64_t i = 0; i < leaves; i++) {
        dp_vec3 p = rng_in_ellipsoid(&r, cc, ce), n = rng_unit(&r), t, bt;
        v3_basis(n, &t, &bt);
        float a = rng_range(&r, 0.0f, 2.0f * PI_F);
        dp_vec3 e1 = v3_mul(v3_add(v3_mul(t, cosf(a)), v3_mul(bt, sinf(a))), 0.5f * s);
        dp_vec3 e2 = v3_mul(v3_cross(n, v3_norm(e1)), 0.5f * s);
        for (int64_t l = 0; l < layers; l++) {
            dp_vec3 q = v3_add(p, v3_mul(n, (float)((double)l * gap) * s));
            TRY(dp_trilist_push_quad(out, v3_sub(v3_sub(q, e1), e2), v3_sub(v3_add(q, e1), e2),
                                     v3_add(v3_add(q, e1), e2), v3_add(v3_sub(q, e1), e2), (float)opacity, err));
        }
    }
    return DP_OK;
}

static const char *const GROUND_KEYS[] = {"procedural", "transform", "opacity", "size", "y", "divisions", NULL};

/* A square of side `size` in the plane y, facing +y, split into divisions^2 quads. */
static dp_status gen_ground(const cJSON *it, const char *pf, dp_trilist *out, dp_error *err)
{
    double opacity, size, y;
    int64_t div;
    TRY(dp_json_check_keys(it, GROUND_KEYS, pf, err));
    TRY(dp_json_num(it, "opacity", 1.0, 0.0, 1.0, &opacity, pf, err));
    TRY(dp_json_num(it, "size", 20.0, 1e-30, 1e30, &size, pf, err));
    TRY(dp_json_num(it, "y", 0.0, -1e30, 1e30, &y, pf, err));
    TRY(dp_json_int(it, "divisions", 1, 1, 4096, &div, pf, err));
    TRY(check_budget(out, 2u * (uint64_t)div * (uint64_t)div, pf, err));
    float h = (float)size * 0.5f, step = (float)size / (float)div, fy = (float)y;
    for (int64_t i = 0; i < div; i++)
        for (int64_t j = 0; j < div; j++) {
            float x0 = -h + step * (float)i, x1 = i + 1 == div ? h : -h + step * (float)(i + 1);
            float z0 = -h + step * (float)j, z1 = j + 1 == div ? h : -h + step * (float)(j + 1);
            TRY(dp_trilist_push_quad(out, v3(x0, fy, z0), v3(x0, fy, z1), v3(x1, fy, z1), v3(x1, fy, z0),
                                     (float)opacity, err));
        }
    return DP_OK;
}

static const char *const GRASS_KEYS[] = {"procedural", "transform", "seed", "opacity", "blades", "size",
                                         "height", "width", "segments", NULL};

/* Tapered, bent blades on a square patch of side `size` around the origin. */
static dp_status gen_grass(const cJSON *it, const char *pf, dp_trilist *out, dp_error *err)
{
    double opacity, size, height, width;
    int64_t blades, seed, segs;
    TRY(dp_json_check_keys(it, GRASS_KEYS, pf, err));
    TRY(dp_json_int(it, "blades", 20000, 1, GEN_MAX_COUNT, &blades, pf, err));
    TRY(dp_json_int(it, "seed", 1, 0, INT64_C(1) << 53, &seed, pf, err));
    TRY(dp_json_num(it, "opacity", 0.85, 0.0, 1.0, &opacity, pf, err));
    TRY(dp_json_num(it, "size", 4.0, 1e-30, 1e30, &size, pf, err));
    TRY(dp_json_num(it, "height", 0.3, 1e-30, 1e30, &height, pf, err));
    TRY(dp_json_num(it, "width", 0.02 * height, 1e-30, 1e30, &width, pf, err));
    TRY(dp_json_int(it, "segments", 3, 1, 16, &segs, pf, err));
    TRY(check_budget(out, (uint64_t)blades * (2u * (uint64_t)segs - 1u), pf, err));
    dp_rng r = dp_rng_make((uint64_t)seed, 0x6772617373ull, 0);
    float hs = 0.5f * (float)size, bh = (float)height;
    for (int64_t i = 0; i < blades; i++) {
        dp_vec3 base = v3(rng_range(&r, -hs, hs), 0.0f, rng_range(&r, -hs, hs));
        float face = rng_range(&r, 0.0f, 2.0f * PI_F), lean = rng_range(&r, 0.1f, 0.5f);
        float hgt = bh * rng_range(&r, 0.6f, 1.0f);
        dp_vec3 side = v3(cosf(face), 0.0f, sinf(face)), bend = v3(-sinf(face), 0.0f, cosf(face));
        dp_vec3 pl = base, pr = base;
        float w0 = 0.5f * (float)width;
        pl = v3_sub(base, v3_mul(side, w0));
        pr = v3_add(base, v3_mul(side, w0));
        for (int64_t k = 1; k <= segs; k++) {
            float t = (float)k / (float)segs;
            dp_vec3 c = v3_add(base, v3_add(v3(0, hgt * t, 0), v3_mul(bend, lean * hgt * t * t)));
            if (k == segs) {
                TRY(dp_trilist_push(out, pl, pr, c, (float)opacity, err));
                break;
            }
            float w = w0 * (1.0f - t);
            dp_vec3 ql = v3_sub(c, v3_mul(side, w)), qr = v3_add(c, v3_mul(side, w));
            TRY(dp_trilist_push_quad(out, pl, pr, qr, ql, (float)opacity, err));
            pl = ql;
            pr = qr;
        }
    }
    return DP_OK;
}

static const char *const HAIR_KEYS[] = {"procedural", "transform", "seed", "opacity", "strands", "segments",
                                        "radius", "length", "width", "curl", "profile", "sides", NULL};

/* One ring of a tube strand: `sides` vertices around p in the plane of u and v
 * (unit, normal to the strand), at distance rad. */
static void tube_ring(dp_vec3 p, dp_vec3 u, dp_vec3 v, float rad, int sides, dp_vec3 *ring)
{
    for (int j = 0; j < sides; j++) {
        float a = 2.0f * PI_F * (float)j / (float)sides;
        ring[j] = v3_add(p, v3_add(v3_mul(u, rad * cosf(a)), v3_mul(v, rad * sinf(a))));
    }
}

/* An end cap: a fan over the ring (sides - 2 triangles), facing `out`. */
static dp_status tube_cap(dp_trilist *out, const dp_vec3 *ring, int sides, int reverse, float opacity, dp_error *err)
{
    for (int j = 1; j + 1 < sides; j++) {
        if (reverse)
            TRY(dp_trilist_push(out, ring[0], ring[j + 1], ring[j], opacity, err));
        else
            TRY(dp_trilist_push(out, ring[0], ring[j], ring[j + 1], opacity, err));
    }
    return DP_OK;
}

/* A hairball: strands rooted on a sphere, wandering outward. Each strand is a
 * ribbon (two triangles a segment, facing along a fixed direction) or, with
 * "profile": "tube", a closed tube of `sides` sides and diameter `width` with
 * end caps, its rings' vertices shared so the tube is watertight (the way fur
 * reaches a triangle renderer). Both follow the same paths for a seed. */
static dp_status gen_hair(const cJSON *it, const char *pf, dp_trilist *out, dp_error *err)
{
    double opacity, radius, length, width, curl;
    int64_t strands, segs, seed, sides;
    TRY(dp_json_check_keys(it, HAIR_KEYS, pf, err));
    TRY(dp_json_int(it, "strands", 5000, 1, GEN_MAX_COUNT, &strands, pf, err));
    TRY(dp_json_int(it, "segments", 8, 1, 256, &segs, pf, err));
    TRY(dp_json_int(it, "seed", 1, 0, INT64_C(1) << 53, &seed, pf, err));
    TRY(dp_json_num(it, "opacity", 0.85, 0.0, 1.0, &opacity, pf, err));
    TRY(dp_json_num(it, "radius", 1.0, 1e-30, 1e30, &radius, pf, err));
    TRY(dp_json_num(it, "length", 0.8 * radius, 1e-30, 1e30, &length, pf, err));
    TRY(dp_json_num(it, "width", 0.006 * radius, 1e-30, 1e30, &width, pf, err));
    TRY(dp_json_num(it, "curl", 0.6, 0.0, 10.0, &curl, pf, err));
    char profile[16];
    TRY(dp_json_str(it, "profile", "ribbon", profile, sizeof profile, pf, err));
    const int tube = !strcmp(profile, "tube");
    if (!tube && strcmp(profile, "ribbon")) {
        char field[96];
        snprintf(field, sizeof field, "%s.profile", pf);
        return dp_fail(err, DP_ERR_INVALID, field, "%s must be \"ribbon\" or \"tube\", not \"%s\"", field, profile);
    }
    TRY(dp_json_int(it, "sides", 3, 3, 32, &sides, pf, err));
    uint64_t per_strand = tube ? 2u * (uint64_t)segs * (uint64_t)sides + 2u * (uint64_t)(sides - 2) : 2u * (uint64_t)segs;
    TRY(check_budget(out, (uint64_t)strands * per_strand, pf, err));
    dp_rng r = dp_rng_make((uint64_t)seed, 0x68616972ull, 0);
    float step = (float)length / (float)segs, hw = 0.5f * (float)width;
    dp_vec3 ring[2][32];
    for (int64_t i = 0; i < strands; i++) {
        dp_vec3 n = rng_unit(&r);
        dp_vec3 p = v3_mul(n, (float)radius * rng_range(&r, 0.5f, 1.0f));
        dp_vec3 d = v3_norm(v3_add(n, v3_mul(rng_unit(&r), 0.8f)));
        dp_vec3 fixed = rng_unit(&r);
        dp_vec3 w = v3_mul(v3_norm(v3_cross(d, fixed)), hw);
        dp_vec3 l = v3_sub(p, w), rr = v3_add(p, w);
        int cur = 0;
        if (tube) {
            tube_ring(p, v3_norm(w), v3_norm(v3_cross(d, w)), hw, (int)sides, ring[cur]);
            TRY(tube_cap(out, ring[cur], (int)sides, 1, (float)opacity, err));
        }
        for (int64_t k = 0; k < segs; k++) {
            d = v3_norm(v3_add(d, v3_mul(rng_unit(&r), (float)curl)));
            p = v3_add(p, v3_mul(d, step));
            dp_vec3 wn = v3_cross(d, fixed);
            if (v3_len(wn) < 1e-3f)
                wn = v3_cross(d, v3(0.0f, 1.0f, 0.0f));
            w = v3_mul(v3_norm(wn), hw);
            if (tube) { /* the next ring, and the quads between the two */
                int nxt = cur ^ 1;
                tube_ring(p, v3_norm(w), v3_norm(v3_cross(d, w)), hw, (int)sides, ring[nxt]);
                for (int j = 0; j < (int)sides; j++) {
                    int j1 = j + 1 == (int)sides ? 0 : j + 1;
                    TRY(dp_trilist_push_quad(out, ring[cur][j], ring[cur][j1], ring[nxt][j1], ring[nxt][j],
                                             (float)opacity, err));
                }
                cur = nxt;
                continue;
            }
            dp_vec3 l2 = v3_sub(p, w), r2 = v3_add(p, w);
            TRY(dp_trilist_push_quad(out, l, rr, r2, l2, (float)opacity, err));
            l = l2;
            rr = r2;
        }
        if (tube)
            TRY(tube_cap(out, ring[cur], (int)sides, 0, (float)opacity, err));
    }
    return DP_OK;
}

static const char *const BLOB_KEYS[] = {"procedural", "transform", "seed", "opacity", "radius", "resolution",
                                        "displacement", NULL};

/* A closed, watertight displaced sphere: a latitude-longitude grid whose shared
 * vertices are computed once, so neighbouring triangles meet exactly. */
static dp_status gen_blob(const cJSON *it, const char *pf, dp_trilist *out, dp_error *err)
{
    double opacity, radius, disp;
    int64_t res, seed;
    TRY(dp_json_check_keys(it, BLOB_KEYS, pf, err));
    TRY(dp_json_int(it, "seed", 1, 0, INT64_C(1) << 53, &seed, pf, err));
    TRY(dp_json_num(it, "opacity", 1.0, 0.0, 1.0, &opacity, pf, err));
    TRY(dp_json_num(it, "radius", 1.0, 1e-30, 1e30, &radius, pf, err));
    TRY(dp_json_int(it, "resolution", 64, 3, 2048, &res, pf, err));
    TRY(dp_json_num(it, "displacement", 0.25, 0.0, 0.9, &disp, pf, err));
    TRY(check_budget(out, 4u * (uint64_t)res * (uint64_t)res, pf, err));
    dp_rng r = dp_rng_make((uint64_t)seed, 0x626c6f62ull, 0);
    dp_vec3 wave_dir[4];
    float wave_k[4], wave_ph[4];
    for (int k = 0; k < 4; k++) {
        wave_dir[k] = rng_unit(&r);
        wave_k[k] = rng_range(&r, 2.0f, 5.0f);
        wave_ph[k] = rng_range(&r, 0.0f, 2.0f * PI_F);
    }
    int nlat = (int)res, nlon = 2 * (int)res;
    size_t nv = (size_t)(nlat - 1) * (size_t)nlon + 2;
    dp_vec3 *v = malloc(nv * sizeof *v);
    if (!v)
        return dp_fail(err, DP_ERR_NOMEM, pf, "out of memory generating blob");
    for (size_t idx = 0; idx < nv; idx++) {
        dp_vec3 dir;
        if (idx + 2 == nv)
            dir = v3(0, 1, 0);
        else if (idx + 1 == nv)
            dir = v3(0, -1, 0);
        else {
            int i = (int)(idx / (size_t)nlon) + 1, j = (int)(idx % (size_t)nlon);
            float th = PI_F * (float)i / (float)nlat, ph = 2.0f * PI_F * (float)j / (float)nlon;
            dir = v3(sinf(th) * cosf(ph), cosf(th), sinf(th) * sinf(ph));
        }
        float f = 0.0f;
        for (int k = 0; k < 4; k++)
            f += 0.25f * sinf(wave_k[k] * v3_dot(dir, wave_dir[k]) + wave_ph[k]);
        v[idx] = v3_mul(dir, (float)radius * (1.0f + (float)disp * f));
    }
#define VID(i, j) ((size_t)((i) - 1) * (size_t)nlon + (size_t)((j) % nlon))
    dp_status st = DP_OK;
    for (int j = 0; j < nlon && st == DP_OK; j++) {
        st = dp_trilist_push(out, v[nv - 2], v[VID(1, j + 1)], v[VID(1, j)], (float)opacity, err);
        if (st == DP_OK)
            st = dp_trilist_push(out, v[nv - 1], v[VID(nlat - 1, j)], v[VID(nlat - 1, j + 1)], (float)opacity, err);
    }
    for (int i = 1; i < nlat - 1 && st == DP_OK; i++)
        for (int j = 0; j < nlon && st == DP_OK; j++)
            st = dp_trilist_push_quad(out, v[VID(i, j)], v[VID(i, j + 1)], v[VID(i + 1, j + 1)], v[VID(i + 1, j)],
                                      (float)opacity, err);
#undef VID
    free(v);
    return st;
}

dp_status dp_procedural(const cJSON *item, const char *prefix, dp_trilist *out, dp_error *err)
{
    char path[160];
    const cJSON *name = cJSON_GetObjectItemCaseSensitive(item, "procedural");
    dp_json_path(path, sizeof path, prefix, "procedural");
    if (!cJSON_IsString(name))
        return dp_fail(err, DP_ERR_INVALID, path, "%s must be a string", path);
    static const struct {
        const char *name;
        dp_status (*fn)(const cJSON *, const char *, dp_trilist *, dp_error *);
    } gens[] = {{"tree", gen_tree}, {"grass", gen_grass}, {"hair", gen_hair}, {"ground", gen_ground},
                {"blob", gen_blob}};
    for (size_t i = 0; i < sizeof gens / sizeof gens[0]; i++)
        if (strcmp(name->valuestring, gens[i].name) == 0)
            return gens[i].fn(item, prefix, out, err);
    return dp_fail(err, DP_ERR_INVALID, path, "%s: unknown generator \"%.40s\" (tree, grass, hair, ground, blob)",
                   path, name->valuestring);
}
