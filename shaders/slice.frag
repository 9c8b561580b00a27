#version 450
#extension GL_GOOGLE_include_directive : require
// 3-D texture slicing: classify the sample (pre-classified RGBA, post-classification through a 1-D
// table, or a pre-integrated 2-D table of front/back values), correct the opacity for the slab the
// ray crosses (the same voxel unit as every other method), and emit premultiplied colour for
// back-to-front "over" blending. The opacity correction mirrors src/optics (extinction, segment_opacity).
layout(std140, binding = 0) uniform Params {
    mat4 view_proj;
    vec4 origin;
    vec4 scale;
    vec4 eye;
    vec4 forward;
    vec4 slab;
    uvec4 mode;    // x: perspective
    vec4 box_lo;   // the volume's box (world, clipped), to cut the first and last slab of each ray
    vec4 box_hi;
    vec4 slices;
} P;
// The block's brick texture: its first sample and its samples (slice.vert).
layout(push_constant) uniform Block { vec4 tex_lo; vec4 tex_size; vec4 box_lo; vec4 box_hi; } B;
// The classification: 0 pre, 1 post, 2 preint; compiled into each pipeline, not branched on.
layout(constant_id = 0) const uint CLASSIFY = 1u;
layout(binding = 1) uniform sampler3D volume;
layout(binding = 2) uniform sampler1D lut;
layout(binding = 3) uniform sampler2D preint;
layout(location = 0) in vec3 v_index;
layout(location = 1) in vec3 v_world;
layout(location = 0) out vec4 o_colour;

#include "opacity.glsl"
#include "preint.glsl"

vec3 texcoord(vec3 index) { return (index - B.tex_lo.xyz + 0.5) / B.tex_size.xyz; }

// The part of this fragment's slab that lies inside the volume, as a length along the ray: a full
// slab inside, less where the ray enters or leaves the box, so that a homogeneous slab integrates to
// the same opacity whatever the slice count. `front` is the slab's start in depth, `depth` its depth.
float slab_length(vec3 dir, float front) {
    float cosv = max(dot(dir, P.forward.xyz), 1e-3);
    vec3 origin = P.mode.x != 0u ? P.eye.xyz : v_world - dir * dot(v_world - P.eye.xyz, P.forward.xyz);
    vec3 inv = 1.0 / dir;
    vec3 ta = (P.box_lo.xyz - origin) * inv, tb = (P.box_hi.xyz - origin) * inv;
    vec3 tmin = min(ta, tb), tmax = max(ta, tb);
    float t_in = max(max(tmin.x, tmin.y), tmin.z), t_out = min(min(tmax.x, tmax.y), tmax.z);
    float s0 = front / cosv, s1 = (front + P.slab.x) / cosv;
    return max(min(s1, t_out) - max(s0, t_in), 0.0);
}

void main() {
    vec3 dir = P.mode.x != 0u ? normalize(v_world - P.eye.xyz) : P.forward.xyz;
    float depth = dot(v_world - P.eye.xyz, P.forward.xyz);
    // Post/pre: the slab is centred on the slice; preint: it starts at the slice.
    float front = CLASSIFY == 2u ? depth : depth - 0.5 * P.slab.x;
    float full = P.slab.x / max(dot(dir, P.forward.xyz), 1e-3);
    float len = slab_length(dir, front);
    if (CLASSIFY == 2u) {
        // Four quarter slabs along the quadratic through the faces and the sample between them:
        // the field is not taken as linear over the whole spacing (post-classification's midpoint
        // sample is otherwise better informed than the two faces alone). The table is for a
        // quarter spacing.
        vec3 step = dir / P.scale.xyz * full;
        float sf = texture(volume, texcoord(v_index)).r;
        float sm = texture(volume, texcoord(v_index + 0.5 * step)).r;
        float sb = texture(volume, texcoord(v_index + step)).r;
        float ratio = len / P.slab.x; // each quarter is len / 4 long, the table a quarter spacing
        // The quadratic through the three samples, at the quarters.
        float q1 = clamp(0.375 * sf + 0.75 * sm - 0.125 * sb, 0.0, 1.0);
        float q3 = clamp(-0.125 * sf + 0.75 * sm + 0.375 * sb, 0.0, 1.0);
        float s[5] = float[5](sf, q1, sm, q3, sb);
        vec4 acc = vec4(0.0);
        for (int k = 0; k < 4; k++) acc += (1.0 - acc.a) * preint_lookup(preint, s[k], s[k + 1], ratio);
        o_colour = acc;
        return;
    }
    vec4 c;
    if (CLASSIFY == 1u) {
        float s = texture(volume, texcoord(v_index)).r;
        float m = float(textureSize(lut, 0));
        c = texture(lut, (s * (m - 1.0) + 0.5) / m);
    } else {
        c = texture(volume, texcoord(v_index));
    }
    float a = segment_opacity(extinction(c.a) * len);
    o_colour = vec4(c.rgb * a, a);
}
