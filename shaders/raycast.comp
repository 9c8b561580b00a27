#version 450
#extension GL_GOOGLE_include_directive : require
// The GPU compute ray caster: one invocation per pixel, the same selection as the CPU ray caster,
// walked front to back with an explicit stack. Mirrors src/cpu/{mod,ray,traverse}.rs; the optical
// model is include/optics.glsl. Node and fit layouts are src/tree/mod.rs's #[repr(C)] structs.

layout(local_size_x = 8, local_size_y = 8) in;

struct Node { uvec3 lo; uint first_child; uvec3 hi; uint info; };
struct Fit { float corners[8]; float mean; float vmin; float vmax; float e0; float e1; float e2; float e3; float pad; };

layout(std430, binding = 0) readonly buffer Nodes { Node nodes[]; };
layout(std430, binding = 1) readonly buffer Fits { Fit fits[]; };
layout(std430, binding = 2) readonly buffer Decisions { uint decisions[]; };
layout(std430, binding = 3) readonly buffer Samples { float samples[]; };
layout(std430, binding = 4) readonly buffer TfX { float tf_x[]; };
layout(std430, binding = 5) readonly buffer TfRgba { vec4 tf_rgba[]; };
layout(std430, binding = 6) readonly buffer Splits { float splits[]; };
layout(std430, binding = 7) readonly buffer Zero { uint zero_prefix[]; };
#define PARAMS_BINDING 8
#include "params.glsl"
layout(rgba32f, binding = 9) writeonly uniform image2D out_image;

#include "optics.glsl"

const uint UNREACHED = 0u, DESCEND = 1u, CONSTANT = 2u, TRILINEAR = 3u, CELL = 4u, EMPTY = 5u, CLIPPED = 6u;
const uint STACK = 64u;

// Ray state (src/cpu/ray.rs RayState).
vec3 R_o, R_d, R_inv, R_view;
vec4 R_acc;

float sample_at(uvec3 c) {
    uvec3 l = c - P.sample_lo.xyz;
    return samples[l.x + P.sample_dims.x * (l.y + P.sample_dims.y * l.z)];
}

float t_plane(uint axis, uint plane) {
    if (R_d[axis] == 0.0) return 1.0 / 0.0;
    return (float(plane) - R_o[axis]) * R_inv[axis];
}

bool ray_done() { return R_acc.a >= P.optics.y; }

bool zero_over(float lo, float hi) {
    uint last = P.counts.z - 1u;
    float b0 = (lo - P.zero.x) * P.zero.y, b1 = (hi - P.zero.x) * P.zero.y;
    uint a = b0 <= 0.0 ? 0u : min(uint(b0), last);
    uint b = b1 <= 0.0 ? 0u : min(uint(b1), last);
    return zero_prefix[b + 1u] == zero_prefix[a];
}

void integrate(float ta, float tb) {
    float cue = P.optics.z;
    float depth = 1.0;
    if (cue > 0.0) {
        float rel = (0.5 * (ta + tb) - P.cam.y) / (P.cam.z - P.cam.y);
        depth = 1.0 - cue * clamp(rel, 0.0, 1.0);
    }
    R_acc = over(R_acc, integrate_segment(tb - ta, R_view, depth));
}

// RayState::integrate_box; with `grads`, PT.g already holds the corner gradients.
void integrate_box(float c[8], uvec3 lo, uvec3 hi, float ta, float tb, bool grads) {
    vec3 lov = vec3(lo), ext = vec3(hi - lo);
    vec3 u0 = (R_o + R_d * ta - lov) / ext;
    vec3 u1 = (R_o + R_d * tb - lov) / ext;
    patch_new(c, u0, u1 - u0, vec3(1.0) / (ext * P.scale.xyz));
    PT.has_grad = grads;
    integrate(ta, tb);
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

void cell(uvec3 c, float ta, float tb) {
    if (tb <= ta) return;
    float k[8];
    float lo = 1.0 / 0.0, hi = -1.0 / 0.0;
    for (uint i = 0u; i < 8u; i++) {
        k[i] = sample_at(c + uvec3(i & 1u, (i >> 1u) & 1u, i >> 2u));
        lo = min(lo, k[i]);
        hi = max(hi, k[i]);
    }
    if (zero_over(lo, hi)) return;
    bool grads = mode(MODE_SHADING) && mode(MODE_CENTRAL);
    if (grads) {
        for (uint i = 0u; i < 8u; i++) PT.g[i] = central_gradient(c + uvec3(i & 1u, (i >> 1u) & 1u, i >> 2u));
    }
    integrate_box(k, c, c + uvec3(1u), ta, tb, grads);
}

uint octant_rank(uint mask, uint o) {
    uint r = 0u;
    for (uint q = 0u; q < o; q++) if ((q & ~mask) == 0u) r++;
    return r;
}

// src/cpu/traverse.rs, with the recursion unrolled onto a stack (children pushed farthest first).
void traverse(float t0, float t1) {
    uint st_node[STACK];
    float st_a[STACK], st_b[STACK];
    uint sp = 0u;
    st_node[0] = 0u; st_a[0] = t0; st_b[0] = t1; sp = 1u;
    while (sp > 0u && !ray_done()) {
        sp--;
        uint i = st_node[sp];
        float ta = st_a[sp], tb = st_b[sp];
        if (tb <= ta) continue;
        Node n = nodes[i];
        uint d = decisions[i];
        if (d == CONSTANT) {
            patch_constant(fits[i].mean);
            integrate(ta, tb);
        } else if (d == TRILINEAR) {
            integrate_box(fits[i].corners, n.lo, n.hi, ta, tb, false);
        } else if (d == CELL) {
            cell(n.lo, ta, tb);
        } else if (d == DESCEND) {
            uint level = n.info & 255u;
            uint mask = (n.info >> 8u) & 7u;
            uint half_ = 1u << (level - 1u);
            float cr_t[3];
            uint cr_a[3];
            uint nc = 0u;
            uint octant = 0u;
            for (uint a = 0u; a < 3u; a++) {
                if ((mask & (1u << a)) == 0u) continue;
                uint plane = n.lo[a] + half_;
                float ts = t_plane(a, plane);
                bool above;
                if (R_d[a] > 0.0) above = ta >= ts;
                else if (R_d[a] < 0.0) above = ta < ts;
                else above = R_o[a] >= float(plane);
                if (above) octant |= 1u << a;
                if (ts > ta && ts < tb) { cr_t[nc] = ts; cr_a[nc] = a; nc++; }
            }
            // Sort the (at most three) crossings.
            for (uint x = 0u; x < nc; x++)
                for (uint y = x + 1u; y < nc; y++)
                    if (cr_t[y] < cr_t[x]) {
                        float tt = cr_t[x]; cr_t[x] = cr_t[y]; cr_t[y] = tt;
                        uint aa = cr_a[x]; cr_a[x] = cr_a[y]; cr_a[y] = aa;
                    }
            // The segments inside this node, nearest first.
            uint seg_oct[4];
            float seg_a[4], seg_b[4];
            uint ns = 0u;
            float t = ta;
            for (uint k = 0u; k <= nc; k++) {
                float t_next = k < nc ? cr_t[k] : tb;
                if (t_next > t) { seg_oct[ns] = octant; seg_a[ns] = t; seg_b[ns] = t_next; ns++; }
                if (k < nc) octant ^= 1u << cr_a[k];
                t = t_next;
            }
            if (level == 1u) {
                for (uint k = 0u; k < ns; k++) {
                    uvec3 c = n.lo + uvec3(seg_oct[k] & 1u, (seg_oct[k] >> 1u) & 1u, (seg_oct[k] >> 2u) & 1u);
                    cell(c, seg_a[k], seg_b[k]);
                    if (ray_done()) return;
                }
            } else {
                for (uint k = ns; k > 0u; k--) {
                    uint child = n.first_child + octant_rank(mask, seg_oct[k - 1u]);
                    // Skipped without a push, as the CPU skips them without a call.
                    uint dc = decisions[child];
                    if (dc == EMPTY || dc == CLIPPED || dc == UNREACHED) continue;
                    if (sp >= STACK) return; // never: the host refuses trees deeper than (STACK − 1) / 3 levels
                    st_node[sp] = child;
                    st_a[sp] = seg_a[k - 1u];
                    st_b[sp] = seg_b[k - 1u];
                    sp++;
                }
            }
        }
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
    if (hit && t1 > t0) traverse(t0, t1);
    vec3 rgb = R_acc.rgb + (1.0 - R_acc.a) * P.background.rgb;
    imageStore(out_image, ivec2(px), vec4(rgb, R_acc.a));
}
