#version 450
#extension GL_GOOGLE_include_directive : require
// Pre-integrated projection: the front value, back value and thickness are interpolated across the
// template (data, not colour), and each fragment looks its segment up in the pre-integrated table.
#include "opacity.glsl"
#include "preint.glsl"
layout(binding = 6) uniform sampler2D preint;
layout(push_constant) uniform Table { vec4 domain; } T; // data lo, 1 / span, table thickness
layout(location = 0) in vec4 v_colour; // unused here: the paper variant reads it
layout(location = 1) in vec4 v_segment;
layout(location = 0) out vec4 o_colour;
void main() {
    vec2 s = clamp((v_segment.xy - T.domain.x) * T.domain.y, 0.0, 1.0);
    vec4 c = preint_lookup(preint, s.x, s.y, v_segment.z / T.domain.z);
    o_colour = vec4(c.rgb * v_segment.w, c.a);
}
