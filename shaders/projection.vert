#version 450
#extension GL_GOOGLE_include_directive : require
// Coherent projection (paper §6; Wilhelms & Van Gelder 1991): the regions of the selection, drawn
// back to front, each as its template's triangles (src/template.rs) placed on its box; an indexed
// draw, so each template vertex is shaded once per region (lavapipe's vertex stage is serial). The vertex evaluates the region's model at the ray's
// entry and exit points and integrates between them with the paper integrator (include/optics.glsl),
// and the rasteriser interpolates the colour; for projection-preint it passes the model and the
// entry and exit points on instead, for per-fragment evaluation and a table lookup. Layouts:
// src/gpu/projection.rs.

struct Region { vec4 lo; vec4 hi; float c[8]; }; // box in sample-index space; lo.w, hi.w: first template vertex, count (bits)
layout(std430, binding = 0) readonly buffer Regions { Region regions[]; };
layout(std430, binding = 1) readonly buffer Templates { vec4 tv[]; }; // per vertex: front, back (unit box)
#define PARAMS_BINDING 2
#include "params.glsl"
#define TF_BINDING 3
#include "tf_block.glsl"
#include "optics.glsl"

const uint MAX_VERTICES = 16u; // src/template.rs MAX_VERTICES

layout(location = 0) out vec4 v_colour;
// projection-preint: the region's model (flat), the entry and exit points in its unit box (affine
// across each template piece), its world extent and the depth-cue factor.
layout(location = 1) flat out vec4 v_c0123;
layout(location = 2) flat out vec4 v_c4567;
layout(location = 3) out vec3 v_front;
layout(location = 4) out vec3 v_back;
layout(location = 5) out vec4 v_extent_cue;

void main() {
    // Indexed draw: index = region × MAX_VERTICES + the template's own vertex.
    Region r = regions[uint(gl_VertexIndex) / MAX_VERTICES];
    uint k = uint(gl_VertexIndex) % MAX_VERTICES;
    v_colour = vec4(0.0);
    v_c0123 = vec4(0.0);
    v_c4567 = vec4(0.0);
    v_front = vec3(0.0);
    v_back = vec3(0.0);
    v_extent_cue = vec4(0.0);
    if (k >= floatBitsToUint(r.hi.w)) {
        // Not a vertex of this region's template (never indexed): outside the view.
        gl_Position = vec4(2.0, 2.0, 0.5, 1.0);
        return;
    }
    uint t = 2u * (floatBitsToUint(r.lo.w) + k);
    vec3 uf = tv[t].xyz, ub = tv[t + 1u].xyz;
    vec3 ext = r.hi.xyz - r.lo.xyz;
    vec3 wf = P.origin.xyz + (r.lo.xyz + uf * ext) * P.scale.xyz;
    vec3 wb = P.origin.xyz + (r.lo.xyz + ub * ext) * P.scale.xyz;
    bool persp = mode(MODE_PERSP);
    vec3 dir = persp ? normalize(wf - P.eye.xyz) : P.forward.xyz;
    // Depth cue at the segment's middle, as src/cpu/ray.rs (ray parameter from the eye or image plane).
    float depth = 1.0;
    if (P.optics.z > 0.0) {
        vec3 mid = 0.5 * (wf + wb);
        float tm = persp ? length(mid - P.eye.xyz) : dot(mid - P.eye.xyz, P.forward.xyz);
        depth = 1.0 - P.optics.z * clamp((tm - P.cam.y) / (P.cam.z - P.cam.y), 0.0, 1.0);
    }
    float c[8] = r.c;
    if (mode(MODE_PREINT)) {
        v_c0123 = vec4(c[0], c[1], c[2], c[3]);
        v_c4567 = vec4(c[4], c[5], c[6], c[7]);
        v_front = uf;
        v_back = ub;
        v_extent_cue = vec4(ext * P.scale.xyz, depth);
    } else {
        patch_new(c, uf, ub - uf, vec3(1.0) / (ext * P.scale.xyz));
        PT.has_grad = false;
        float len = distance(wf, wb);
        v_colour = paper(len, -dir);
        v_colour.rgb *= depth;
    }
    gl_Position = P.view_proj * vec4(wf, 1.0);
}
