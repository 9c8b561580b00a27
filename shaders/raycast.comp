#version 450
#extension GL_GOOGLE_include_directive : require
// The GPU compute ray caster: one invocation per pixel, the same selection as the CPU ray caster,
// flattened to a region id per cell (src/gpu/raycast.rs `flatten`) and walked front to back cell
// by cell (a 3-D DDA): no stack, so nothing can overflow. Mirrors src/cpu/{mod,ray}.rs and the
// segments of src/cpu/traverse.rs; the optical model is include/optics.glsl.

layout(local_size_x = 8, local_size_y = 8) in;

// The coarse regions as src/gpu/raycast.rs `RegionRecord` packs them: three texels each (the bits
// of the model's corners, a constant region's all its mean; the box in cells, 16 bits a number),
// P.counts.z to a row. An image, not a storage buffer: lavapipe loads a storage buffer at per-lane
// addresses with a loop over its lanes, and every segment fetches a record.
layout(binding = 0) uniform usampler2D coarse;
// Samples, the region per cell and the drawn flag per brick are 3-D images fetched by integer
// coordinates, which a GPU caches in 3-D tiles (on lavapipe a fetch costs what a storage load does).
layout(binding = 1) uniform sampler3D samples;
#define PARAMS_BINDING 2
#include "params.glsl"
#define TF_BINDING 3
#include "tf_block.glsl"
layout(rgba32f, binding = 6) writeonly uniform image2D out_image;
layout(binding = 7) uniform usampler3D regions;
layout(binding = 8) uniform usampler3D bricks;

#include "optics.glsl"

// Region ids: nothing drawn, an exact cell, FIRST_REGION + the record of a coarse region.
const uint UNDRAWN = 0u, EXACT_CELL = 1u, FIRST_REGION = 2u;
const uint BRICK = 8u;

// Ray state (src/cpu/ray.rs RayState).
vec3 R_o, R_d, R_inv, R_view;
vec4 R_acc;

// Texel fetches are clamped into their image: the lanes of a CPU rasteriser that a branch has
// masked off still fetch, at whatever cell they hold, and an image has no bounds check.
float sample_at(uvec3 c) {
    ivec3 l = clamp(ivec3(c) - ivec3(P.sample_lo.xyz), ivec3(0), ivec3(P.sample_dims.xyz) - 1);
    return texelFetch(samples, l, 0).r;
}

bool ray_done() { return R_acc.a >= P.optics.y; }

void integrate(float ta, float tb) {
    float cue = P.optics.z;
    float depth = 1.0;
    if (cue > 0.0) {
        float rel = (0.5 * (ta + tb) - P.cam.y) / (P.cam.z - P.cam.y);
        depth = 1.0 - cue * clamp(rel, 0.0, 1.0);
    }
    R_acc = over(R_acc, integrate_segment(tb - ta, R_view, depth));
}

vec3 central_gradient(uvec3 c) {
    vec3 g;
    for (uint a = 0u; a < 3u; a++) {
        uvec3 lo = c, hi = c;
        lo[a] = c[a] > 0u ? c[a] - 1u : 0u;
        hi[a] = min(c[a] + 1u, P.dims[a] - 1u);
        g[a] = (sample_at(hi) - sample_at(lo)) / (float(hi[a] - lo[a]) * P.scale[a]);
    }
    return g;
}

// The ray parameter where it leaves cell `c` through each axis' far plane (∞ along an axis it
// does not move on): computed from integer planes, as the CPU computes crossings, and for all three
// axes at once (indexing a vector by a per-ray axis is slow on a CPU rasteriser).
vec3 exits(ivec3 c, ivec3 step_) {
    vec3 planes = vec3(c + max(step_, ivec3(0)));
    vec3 t = (planes - R_o) * R_inv;
    return mix(t, vec3(1.0 / 0.0), equal(step_, ivec3(0)));
}

// Where a walk is: the cell, its exits, and the coarse region open since `open_t`.
ivec3 W_c, W_step;
vec3 W_next;
float W_t;
uint W_open;
float W_open_t;

// The next segment to integrate, front to back: an exact cell (`EXACT_CELL`, its cell in `cell_out`)
// or a coarse region leaving (its id), over [sa, sb]; `UNDRAWN` when the walk reached t1. Ties are
// taken one axis at a time (x, then y, then z; the cell between gets an empty segment), as the CPU
// traversal takes them.
uint next_segment(float t1, out uvec3 cell_out, out float sa, out float sb) {
    uvec3 cells = P.cells.xyz;
    while (W_t < t1) {
        bool mx = W_next.x <= W_next.y && W_next.x <= W_next.z;
        bool my = !mx && W_next.y <= W_next.z;
        float te = min(min(min(W_next.x, W_next.y), W_next.z), t1);
        uvec3 uc = uvec3(clamp(W_c, ivec3(0), ivec3(cells) - 1));
        uvec3 b = uc / BRICK;
        bool drawn = texelFetch(bricks, ivec3(b), 0).r != 0u;
        uint id = drawn ? texelFetch(regions, ivec3(uc), 0).r : UNDRAWN;
        if (id != W_open && te > W_t) {
            uint closing = W_open;
            float from = W_open_t;
            W_open = id >= FIRST_REGION ? id : UNDRAWN;
            W_open_t = W_t;
            // The region ends where this cell begins; the cell is looked at again next call.
            if (closing >= FIRST_REGION) { sa = from; sb = W_t; return closing; }
        }
        if (!drawn) {
            // Out of the brick in one step: through the nearest of its far planes; on the other
            // axes the cell is where the ray is, kept inside the brick against rounding.
            ivec3 first = ivec3(b * BRICK), last = min(first + int(BRICK), ivec3(cells)) - 1;
            vec3 planes = vec3(mix(first, last + 1, greaterThan(W_step, ivec3(0))));
            vec3 tb = mix((planes - R_o) * R_inv, vec3(1.0 / 0.0), equal(W_step, ivec3(0)));
            bool bx = tb.x <= tb.y && tb.x <= tb.z;
            bool by = !bx && tb.y <= tb.z;
            bvec3 out_axis = bvec3(bx, by, !bx && !by);
            float t_out = min(min(tb.x, tb.y), tb.z);
            if (t_out >= t1) { W_t = t1; break; }
            vec3 at = floor(R_o + R_d * t_out);
            ivec3 beyond = mix(first - 1, last + 1, greaterThan(W_step, ivec3(0)));
            W_c = mix(clamp(ivec3(at), first, last), beyond, out_axis);
            W_t = max(t_out, W_t);
            if (any(lessThan(W_c, ivec3(0))) || any(greaterThanEqual(W_c, ivec3(cells)))) W_t = t1;
            else W_next = exits(W_c, W_step);
            continue;
        }
        bool exact = id == EXACT_CELL && te > W_t;
        sa = W_t; sb = te; cell_out = uc;
        W_t = te;
        W_c += ivec3(mx, my, !mx && !my) * W_step;
        if (any(lessThan(W_c, ivec3(0))) || any(greaterThanEqual(W_c, ivec3(cells)))) W_t = t1;
        else W_next = exits(W_c, W_step);
        if (exact) return EXACT_CELL;
    }
    if (W_open >= FIRST_REGION) {
        sa = W_open_t; sb = t1;
        uint closing = W_open;
        W_open = UNDRAWN;
        return closing;
    }
    return UNDRAWN;
}

// Walks the cells the ray crosses in [t0, t1] front to back, integrating one segment per turn of
// the loop: on a SIMD rasteriser the rays of a batch then integrate together instead of each
// waiting through the others' integrations.
void walk(float t0, float t1) {
    vec3 x = R_o + R_d * t0;
    W_step = ivec3(sign(R_d));
    vec3 f = floor(x);
    // On a face, moving down: the cell below.
    W_c = clamp(ivec3(f) - ivec3(lessThan(R_d, vec3(0.0))) * ivec3(equal(x, f)), ivec3(0), ivec3(P.cells.xyz) - 1);
    W_next = exits(W_c, W_step);
    W_t = t0;
    W_open = UNDRAWN;
    W_open_t = t0;
    for (;;) {
        uvec3 c;
        float sa, sb;
        uint seg = next_segment(t1, c, sa, sb);
        if (seg == UNDRAWN) return;
        // One patch for both kinds of segment, its inputs selected: a CPU rasteriser runs both
        // sides of a branch its lanes disagree on, and a GPU diverges.
        bool exact = seg == EXACT_CELL;
        uint record = exact ? 0u : seg - FIRST_REGION;
        ivec2 at = ivec2(3u * (record % P.counts.z), record / P.counts.z);
        vec4 c0123 = uintBitsToFloat(texelFetch(coarse, at, 0));
        vec4 c4567 = uintBitsToFloat(texelFetch(coarse, at + ivec2(1, 0), 0));
        uvec3 box = texelFetch(coarse, at + ivec2(2, 0), 0).xyz;
        uvec3 lo = uvec3(box.x & 0xffffu, box.x >> 16u, box.y & 0xffffu);
        uvec3 hi = uvec3(box.y >> 16u, box.z & 0xffffu, box.z >> 16u);
        float k[8];
        for (uint i = 0u; i < 8u; i++) {
            float fit = i < 4u ? c0123[i] : c4567[i - 4u];
            k[i] = exact ? sample_at(c + uvec3(i & 1u, (i >> 1u) & 1u, i >> 2u)) : fit;
        }
        bool grads = exact && mode(MODE_SHADING) && mode(MODE_CENTRAL);
        if (grads) {
            for (uint i = 0u; i < 8u; i++) PT.g[i] = central_gradient(c + uvec3(i & 1u, (i >> 1u) & 1u, i >> 2u));
        }
        // src/cpu/ray.rs integrate_box (a cell is a box of one cell).
        vec3 lov = exact ? vec3(c) : vec3(lo);
        vec3 ext = exact ? vec3(1.0) : vec3(hi - lo);
        vec3 u0 = (R_o + R_d * sa - lov) / ext;
        vec3 u1 = (R_o + R_d * sb - lov) / ext;
        patch_new(k, u0, u1 - u0, vec3(1.0) / (ext * P.scale.xyz));
        PT.has_grad = grads;
        integrate(sa, sb);
        if (ray_done()) return;
    }
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= P.size.x || px.y >= P.size.y) return;
    if (mode(MODE_PATTERN)) {
        imageStore(out_image, ivec2(px), vec4(float(px.x), float(px.y), 0.0, 1.0));
        return;
    }
    // Camera::ray
    float sx = (2.0 * (float(px.x) + 0.5) / float(P.size.x) - 1.0) * P.cam.w;
    float sy = 1.0 - 2.0 * (float(px.y) + 0.5) / float(P.size.y);
    vec3 origin, dir;
    if (mode(MODE_PERSP)) {
        origin = P.eye.xyz;
        dir = normalize(P.forward.xyz + (P.right.xyz * sx + P.up.xyz * sy) * P.cam.x);
    } else {
        origin = P.eye.xyz + (P.right.xyz * sx + P.up.xyz * sy) * P.cam.x;
        dir = P.forward.xyz;
    }
    R_o = (origin - P.origin.xyz) / P.scale.xyz;
    R_d = dir / P.scale.xyz;
    R_inv = vec3(1.0) / R_d;
    R_view = -dir;
    R_acc = vec4(0.0);
    // RayState::clip
    float t0 = 0.0, t1 = 1.0 / 0.0;
    bool hit = true;
    for (uint a = 0u; a < 3u; a++) {
        if (R_d[a] == 0.0) {
            if (R_o[a] < P.clip_lo[a] || R_o[a] > P.clip_hi[a]) hit = false;
            continue;
        }
        float ta = (P.clip_lo[a] - R_o[a]) * R_inv[a], tb = (P.clip_hi[a] - R_o[a]) * R_inv[a];
        t0 = max(t0, min(ta, tb));
        t1 = min(t1, max(ta, tb));
    }
    if (hit && t1 > t0) walk(t0, t1);
    vec3 rgb = R_acc.rgb + (1.0 - R_acc.a) * P.background.rgb;
    imageStore(out_image, ivec2(px), vec4(rgb, R_acc.a));
}
