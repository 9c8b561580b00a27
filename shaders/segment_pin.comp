#version 450
#extension GL_GOOGLE_include_directive : require
// Test harness: one segment per invocation through include/optics.glsl, so tests/gpu.rs can pin
// the GLSL optical model to src/optics segment by segment, not only through whole images
// (src/gpu/segment_pin.rs builds the inputs).

layout(local_size_x = 64) in;

#define PARAMS_BINDING 0
#include "params.glsl"
#define TF_BINDING 1
#include "tf_block.glsl"

// src/gpu/segment_pin.rs `PinSegment`: corner values, then u0 (w: length), du, 1 / extent.
struct Segment { float c[8]; vec4 u0; vec4 du; vec4 inv_extent; };
layout(std430, binding = 4) readonly buffer Segments { Segment segments[]; };
layout(std430, binding = 5) writeonly buffer Results { vec4 results[]; };

#include "optics.glsl"

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= P.size.x) return; // the segment count
    Segment s = segments[i];
    patch_new(s.c, s.u0.xyz, s.du.xyz, s.inv_extent.xyz);
    PT.has_grad = false;
    results[i] = integrate_segment(s.u0.w, vec3(0.0, 0.0, 1.0), 1.0);
}
