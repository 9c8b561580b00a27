#version 450
#extension GL_GOOGLE_include_directive : require
// Pre-integrated projection: the ray's entry and exit points (in the region's unit box) are
// interpolated across the template — exactly, under parallel projection, since they are affine on
// each piece — so each fragment evaluates the region's model at both, and looks its segment up in
// the pre-integrated table: colour is never interpolated, the paper's §7.1 error source.
#include "opacity.glsl"
#include "preint.glsl"
layout(binding = 6) uniform sampler2D preint;
layout(push_constant) uniform Table { vec4 domain; } T; // data lo, 1 / span, table thickness
layout(location = 0) in vec4 v_colour; // unused here: the paper variant reads it
layout(location = 1) flat in vec4 v_c0123;
layout(location = 2) flat in vec4 v_c4567;
layout(location = 3) in vec3 v_front;
layout(location = 4) in vec3 v_back;
layout(location = 5) in vec4 v_extent_cue;
layout(location = 0) out vec4 o_colour;

float model(vec3 u) {
    vec4 x = mix(vec4(v_c0123.xz, v_c4567.xz), vec4(v_c0123.yw, v_c4567.yw), u.x); // c0 c2 c4 c6 -> c1 c3 c5 c7
    vec2 y = mix(x.xz, x.yw, u.y);
    return mix(y.x, y.y, u.z);
}

// Pieces per fragment at most: a region's segment is cut into pieces about the table's thickness
// long, so the model is taken as linear over one piece (not the whole region: along a ray it is
// cubic) and each lookup is near the thickness the table was integrated for.
const float MAX_PIECES = 16.0;

float normalised(vec3 u) { return clamp((model(u) - T.domain.x) * T.domain.y, 0.0, 1.0); }

void main() {
    vec3 uf = clamp(v_front, 0.0, 1.0), ub = clamp(v_back, 0.0, 1.0);
    float len = length((ub - uf) * v_extent_cue.xyz);
    float n = clamp(ceil(len / T.domain.z), 1.0, MAX_PIECES);
    float ratio = len / (n * T.domain.z);
    float sa = normalised(uf);
    vec4 acc = vec4(0.0);
    for (float k = 1.0; k <= n; k += 1.0) {
        float sb = normalised(mix(uf, ub, k / n));
        acc += (1.0 - acc.a) * preint_lookup(preint, sa, sb, ratio);
        sa = sb;
    }
    o_colour = vec4(acc.rgb * v_extent_cue.w, acc.a);
}
