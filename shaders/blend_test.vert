#version 450
// Test geometry for the driver's graphics pipeline: one rectangle per instance, given in pixels,
// covering [x0, x1) × [y0, y1) of a W × H target (push constants hold the target size).
layout(push_constant) uniform Push { vec4 size; } pc;
layout(std430, binding = 0) readonly buffer Quads { vec4 rect[]; } quads;
layout(location = 0) out vec4 v_colour;
layout(location = 1) out vec3 v_tex;
void main() {
    uint q = gl_InstanceIndex;
    vec4 r = quads.rect[2u * q];
    vec2 corner = vec2((gl_VertexIndex & 1) != 0 ? r.z : r.x, (gl_VertexIndex & 2) != 0 ? r.w : r.y);
    gl_Position = vec4(corner / pc.size.xy * 2.0 - 1.0, 0.0, 1.0);
    v_colour = quads.rect[2u * q + 1u];
    v_tex = vec3(corner / pc.size.xy, pc.size.z);
}
