// The optical model, mirrored line for line from src/optics/{mod,patch,shading}.rs and
// src/transfer.rs (extinction). tests/gpu.rs pins the two together: change both or neither.
//
// Expects, before inclusion: include/tf_block.glsl (`tf_x(i)` breakpoints, `tf_rgba(i)` colour and
// opacity per voxel unit, `split_at(i)` breakpoints plus shading-range ends, sorted), and the `P`
// uniform block (see raycast.comp) with counts.x = #tf points, counts.y = #splits.

#include "opacity.glsl"

const uint MAX_DEPTH = 12u;

// ---- transfer function (src/transfer.rs) ----

// Number of breakpoints <= s.
uint tf_segment_of(float s) {
    uint lo = 0u, hi = P.counts.x;
    while (lo < hi) {
        uint mid = (lo + hi) / 2u;
        if (tf_x(mid) <= s) lo = mid + 1u; else hi = mid;
    }
    return lo;
}

vec4 tf_eval_segment(uint j, float s) {
    uint n = P.counts.x;
    if (j == 0u) return tf_rgba(0);
    if (j >= n) return tf_rgba(n - 1u);
    float x0 = tf_x(j - 1u), x1 = tf_x(j);
    if (x1 <= x0) return tf_rgba(j);
    float t = clamp((s - x0) / (x1 - x0), 0.0, 1.0);
    vec4 a = tf_rgba(j - 1u), b = tf_rgba(j);
    return a + t * (b - a);
}

vec4 tf_eval(float s) {
    return tf_eval_segment(tf_segment_of(s), s);
}

bool tf_segment_is_flat(uint j) {
    return j == 0u || j >= P.counts.x || tf_rgba(j - 1u) == tf_rgba(j);
}

// First split index i with split_at(i) > x (strict = false) or >= x (strict = true).
uint splits_partition(float x, bool strict) {
    uint lo = 0u, hi = P.counts.y;
    while (lo < hi) {
        uint mid = (lo + hi) / 2u;
        bool below = strict ? (split_at(mid) < x) : (split_at(mid) <= x);
        if (below) lo = mid + 1u; else hi = mid;
    }
    return lo;
}

// ---- the cubic along a ray (src/optics/patch.rs) ----

struct Patch {
    float c[8];
    vec3 u0;
    vec3 du;
    vec3 inv_extent;
    vec4 cubic;
    bool has_grad;
    vec3 g[8];
};

// The patch being integrated. A global, not a parameter: GLSL copies structs passed to functions,
// and this one is large (the Rust passes `&Patch`).
Patch PT;

float cubic_eval(vec4 c, float t) { return c.x + t * (c.y + t * (c.z + t * c.w)); }
float cubic_deriv(vec4 c, float t) { return c.y + t * (2.0 * c.z + t * 3.0 * c.w); }

// Turning points strictly inside (0, 1), ascending; returns their number.
uint cubic_extrema(vec4 cu, out float r0, out float r1) {
    float qa = 3.0 * cu.w, qb = 2.0 * cu.z, qc = cu.y;
    uint n = 0u;
    r0 = 0.0; r1 = 0.0;
    float scale = max(abs(qa), max(abs(qb), abs(qc)));
    if (scale == 0.0) return 0u;
    float roots[2];
    uint m = 0u;
    if (abs(qa) <= 1e-7 * scale) {
        if (qb != 0.0) { roots[0] = -qc / qb; m = 1u; }
    } else {
        float disc = qb * qb - 4.0 * qa * qc;
        if (disc > 0.0) {
            float q = -0.5 * (qb + sign(qb) * sqrt(disc));
            if (qb == 0.0) q = -0.5 * sqrt(disc); // Rust's signum(0.0) is 1
            float x1 = q / qa;
            float x2 = (q != 0.0) ? qc / q : -qb / qa;
            roots[0] = min(x1, x2); roots[1] = max(x1, x2); m = 2u;
        }
    }
    float out_r[2] = float[2](0.0, 0.0);
    for (uint k = 0u; k < m; k++) {
        if (roots[k] > 0.0 && roots[k] < 1.0) { out_r[n] = roots[k]; n++; }
    }
    if (n == 2u && out_r[0] > out_r[1]) { float t = out_r[0]; out_r[0] = out_r[1]; out_r[1] = t; }
    r0 = out_r[0]; r1 = out_r[1];
    return n;
}

float cubic_solve_monotone(vec4 cu, float v, float a, float b) {
    bool increasing = cubic_eval(cu, b) >= cubic_eval(cu, a);
    float t = 0.5 * (a + b);
    for (int it = 0; it < 40; it++) {
        float f = cubic_eval(cu, t) - v;
        if (f == 0.0) return t;
        if ((f > 0.0) == increasing) b = t; else a = t;
        float d = cubic_deriv(cu, t);
        float newton = t - f / d;
        t = (d != 0.0 && newton > a && newton < b) ? newton : 0.5 * (a + b);
        if (b - a <= 1e-7) break;
    }
    return clamp(t, a, b);
}

// Patch::new, into PT (gradients are left as they are: the caller sets has_grad and g).
void patch_new(float c[8], vec3 u0, vec3 du, vec3 inv_extent) {
    PT.c = c; PT.u0 = u0; PT.du = du; PT.inv_extent = inv_extent;
    vec2 e[4];
    for (int k = 0; k < 4; k++) {
        float a = c[2 * k], b = c[2 * k + 1];
        e[k] = vec2(a + (b - a) * u0.x, (b - a) * du.x);
    }
    vec3 f[2];
    for (int k = 0; k < 2; k++) {
        vec2 a = e[2 * k], b = e[2 * k + 1];
        vec2 d = b - a;
        f[k] = vec3(a.x + d.x * u0.y, a.y + d.x * du.y + d.y * u0.y, d.y * du.y);
    }
    vec3 d = f[1] - f[0];
    float pz = u0.z, qz = du.z;
    PT.cubic = vec4(f[0].x + d.x * pz, f[0].y + d.x * qz + d.y * pz, f[0].z + d.y * qz + d.z * pz, d.z * qz);
}

float trilinear8(float c[8], vec3 u) {
    float x00 = mix(c[0], c[1], u.x), x10 = mix(c[2], c[3], u.x);
    float x01 = mix(c[4], c[5], u.x), x11 = mix(c[6], c[7], u.x);
    return mix(mix(x00, x10, u.y), mix(x01, x11, u.y), u.z);
}

vec3 patch_gradient(float t) {
    vec3 u = clamp(PT.u0 + PT.du * t, vec3(0.0), vec3(1.0));
    if (PT.has_grad) {
        float gx[8], gy[8], gz[8];
        for (int k = 0; k < 8; k++) { gx[k] = PT.g[k].x; gy[k] = PT.g[k].y; gz[k] = PT.g[k].z; }
        return vec3(trilinear8(gx, u), trilinear8(gy, u), trilinear8(gz, u));
    }
    float c[8] = PT.c;
    float dx = mix(mix(c[1] - c[0], c[3] - c[2], u.y), mix(c[5] - c[4], c[7] - c[6], u.y), u.z);
    float dy = mix(mix(c[2] - c[0], c[3] - c[1], u.x), mix(c[6] - c[4], c[7] - c[5], u.x), u.z);
    float dz = mix(mix(c[4] - c[0], c[5] - c[1], u.x), mix(c[6] - c[2], c[7] - c[3], u.x), u.y);
    return vec3(dx, dy, dz) * PT.inv_extent;
}

// ---- shading (src/optics/shading.rs) ----

bool shading_on() { return mode(MODE_SHADING); }

bool in_shade_range(float s) { return s >= P.shade2.y && s <= P.shade2.z; }

vec3 light(vec3 rgb, vec3 g, vec3 view) {
    float len = length(g);
    vec3 n = len > 0.0 ? g / len : vec3(0.0);
    if (dot(n, view) < 0.0) n = -n;
    vec3 l = P.light_dir.xyz;
    float diff = max(dot(n, l), 0.0);
    vec3 hv = l + view;
    float hl = length(hv);
    vec3 h = hl > 0.0 ? hv / hl : vec3(0.0);
    float spec = diff > 0.0 ? pow(max(dot(n, h), 0.0), P.shade.w) : 0.0;
    vec3 lc = P.light_colour.rgb;
    vec3 lit = rgb * (P.shade.x + P.shade.y * diff) * lc + P.shade.z * spec * lc;
    return (1.0 - P.shade2.x) * rgb + P.shade2.x * lit;
}

vec3 shade_point(vec3 rgb, float s, vec3 g, vec3 view) {
    if (in_shade_range(s) && length(g) >= P.shade2.w) return light(rgb, g, view);
    return rgb;
}

// ---- integrators (src/optics/mod.rs) ----

vec4 over(vec4 front, vec4 back) {
    float w = 1.0 - front.a;
    return vec4(front.rgb + w * back.rgb, front.a + w * back.a);
}

float max_diff(vec4 a, vec4 b) {
    vec4 d = abs(a - b);
    return max(max(d.r, d.g), max(d.b, d.a));
}

vec4 constant_slab(vec3 rgb, float kappa, float len) {
    float alpha = segment_opacity(kappa * len);
    return vec4(rgb * alpha, alpha);
}

vec4 paper(float len, vec3 view) {
    float s0 = cubic_eval(PT.cubic, 0.0), s1 = cubic_eval(PT.cubic, 1.0);
    vec4 c0 = tf_eval(s0), c1 = tf_eval(s1);
    float alpha = 0.5 * (c0.a + c1.a);
    vec3 rgb = 0.5 * (c0.rgb + c1.rgb);
    if (shading_on() && (in_shade_range(s0) || in_shade_range(s1))) {
        vec3 g0 = patch_gradient(0.0), g1 = patch_gradient(1.0);
        bool ok0 = length(g0) >= P.shade2.w, ok1 = length(g1) >= P.shade2.w;
        if (ok0 || ok1) {
            vec3 g = (ok0 && ok1) ? 0.5 * (g0 + g1) : (ok0 ? g0 : g1);
            rgb = light(tf_eval(0.5 * (s0 + s1)).rgb, g, view);
        }
    }
    return constant_slab(rgb, extinction(alpha), len);
}

// State: rgb + kappa.
vec4 state(uint seg, float t, vec3 view) {
    float s = cubic_eval(PT.cubic, t);
    vec4 c = tf_eval_segment(seg, s);
    vec3 rgb = c.rgb;
    if (shading_on()) rgb = shade_point(rgb, s, patch_gradient(t), view);
    return vec4(rgb, extinction(c.a));
}

vec4 step2(vec4 a, vec4 b, float h) {
    float k = a.w + b.w;
    float alpha = segment_opacity(0.5 * k * h);
    vec3 rgb = k > 0.0 ? (a.rgb * a.w + b.rgb * b.w) / k * alpha : vec3(0.0);
    return vec4(rgb, alpha);
}

vec4 richardson(vec4 fine, vec4 coarse) {
    vec4 r = fine + (fine - coarse) / 3.0;
    return vec4(max(r.rgb, vec3(0.0)), clamp(r.a, 0.0, 1.0));
}

struct Span { float ta; float tb; vec4 a; vec4 b; vec4 whole; };

// Accurate's bisection (src/optics/mod.rs `bisect_span`), depth first and without a stack: a span
// is its depth and index among the spans of that depth, its ends t0 + width · index / 2^depth, so
// the span after an accepted one is found by climbing out of the far halves, and its far end's
// state — a midpoint met before — is computed again. Each turn of the loop evaluates one state,
// a midpoint or such a far end: a CPU rasteriser runs every branch of a loop's body on every
// turn, and pays a loop over its lanes at every access to a per-lane indexed stack.
vec4 bisect(uint seg, Span piece, float len, vec3 view) {
    float t0 = piece.ta, width = piece.tb - piece.ta, h0 = width * len;
    // P.optics.w: the deepest bisection allowed (the GPU integrates fast as accurate); MAX_DEPTH
    // keeps 2^depth and the span indices exact in a float.
    uint max_depth = min(uint(P.optics.w), MAX_DEPTH);
    uint depth = 0u, index = 0u;
    vec4 a = piece.a, b = piece.b, whole = piece.whole;
    vec4 outc = vec4(0.0);
    bool far_end = false; // this turn evaluates the span's far end, not its midpoint
    for (;;) {
        float h = ldexp(h0, -int(depth));
        float k = far_end ? float(index + 1u) : float(2u * index + 1u);
        vec4 m = state(seg, t0 + width * ldexp(k, -int(depth + (far_end ? 0u : 1u))), view);
        if (far_end) {
            b = m;
            whole = step2(a, b, h);
            far_end = false;
            continue;
        }
        vec4 left = step2(a, m, 0.5 * h), right = step2(m, b, 0.5 * h);
        vec4 halves = over(left, right);
        if (depth < max_depth && max_diff(halves, whole) > P.optics.x * h) {
            depth++;
            index *= 2u;
            b = m;
            whole = left;
            continue;
        }
        outc = over(outc, richardson(halves, whole));
        if (outc.a >= P.optics.y) break;
        while ((index & 1u) == 1u) {
            index >>= 1u;
            depth--;
        }
        if (depth == 0u) break;
        index++;
        a = b;
        if (index + 1u == 1u << depth) {
            b = piece.b;
            whole = step2(a, b, ldexp(h0, -int(depth)));
        } else {
            far_end = true;
        }
    }
    return outc;
}

vec4 piece(float ta, float tb, float len, vec3 view) {
    uint seg = tf_segment_of(cubic_eval(PT.cubic, 0.5 * (ta + tb)));
    vec4 a = state(seg, ta, view);
    vec4 b = state(seg, tb, view);
    float h = (tb - ta) * len;
    if (a.w == 0.0 && b.w == 0.0) return vec4(0.0);
    if (!shading_on() && tf_segment_is_flat(seg)) return constant_slab(a.rgb, a.w, h);
    return bisect(seg, Span(ta, tb, a, b, step2(a, b, h)), len, view);
}

vec4 accurate(float len, vec3 view) {
    float e0, e1;
    uint n_ext = cubic_extrema(PT.cubic, e0, e1);
    float cuts[4] = float[4](0.0, 0.0, 0.0, 1.0);
    if (n_ext >= 1u) cuts[1] = e0;
    if (n_ext >= 2u) cuts[2] = e1;
    cuts[1u + n_ext] = 1.0;
    vec4 acc = vec4(0.0);
    for (uint w = 0u; w <= n_ext; w++) {
        float ta = cuts[w], tb = cuts[w + 1u];
        float sa = cubic_eval(PT.cubic, ta), sb = cubic_eval(PT.cubic, tb);
        float lo = min(sa, sb), hi = max(sa, sb);
        uint first = splits_partition(lo, false);
        uint last = splits_partition(hi, true);
        uint count = last > first ? last - first : 0u;
        float t_prev = ta;
        for (uint k = 0u; k <= count; k++) {
            float t_next;
            if (k == count) {
                t_next = tb;
            } else {
                float x = sb >= sa ? split_at(first + k) : split_at(last - 1u - k);
                t_next = cubic_solve_monotone(PT.cubic, x, t_prev, tb);
            }
            if (t_next > t_prev) {
                acc = over(acc, piece(t_prev, t_next, len, view));
                if (acc.a >= P.optics.y) return acc;
            }
            t_prev = t_next;
        }
    }
    return acc;
}

vec4 integrate_segment(float len, vec3 view, float depth) {
    if (len <= 0.0) return vec4(0.0);
    vec4 r = mode(MODE_ACCURATE) ? accurate(len, view) : paper(len, view);
    if (depth != 1.0) r.rgb *= depth;
    return r;
}
