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

void main() {
    vec3 uf = clamp(v_front, 0.0, 1.0), ub = clamp(v_back, 0.0, 1.0);
    vec2 s = clamp((vec2(model(uf), model(ub)) - T.domain.x) * T.domain.y, 0.0, 1.0);
    float len = length((ub - uf) * v_extent_cue.xyz);
    vec4 c = preint_lookup(preint, s.x, s.y, len / T.domain.z);
    o_colour = vec4(c.rgb * v_extent_cue.w, c.a);
}
