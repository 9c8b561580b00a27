#version 450
// 3-D texture slicing: the slice polygons, made here from each block's box and the slice plane's
// depth, so a frame uploads no geometry. One instance per slice that cuts the block, twelve
// vertices each: a fan of four triangles over the up to six points where the plane meets the box's
// edges. The points come around the polygon in order by walking the box from its corner nearest
// the eye to the farthest along three paths (x then y, y then z, z then x), with the edge between
// each pair of paths in between (the path scheme of Rezk-Salama & Kolb); where the plane misses
// that edge the path's point repeats, and the extra triangles are empty.
layout(std140, binding = 0) uniform Params {
    mat4 view_proj;
    vec4 origin;   // world position of sample index 0
    vec4 scale;    // world units per index step
    vec4 eye;      // eye (perspective) or image-plane centre (orthographic)
    vec4 forward;
    vec4 slab;     // x: slice spacing (world units), y: 1 / table size (preint), z: table size
    uvec4 mode;    // x: perspective (the classification is slice.frag's specialization constant)
    vec4 box_lo;
    vec4 box_hi;
    vec4 slices;   // x: depth of the first slice's plane reference (the volume's farthest depth), y: its offset in spacings
} P;
// The block: its brick's texture (first sample, samples; w of the first: the block's first slice)
// and its box in world space.
layout(push_constant) uniform Block { vec4 tex_lo; vec4 tex_size; vec4 box_lo; vec4 box_hi; } B;
layout(location = 0) out vec3 v_index;
layout(location = 1) out vec3 v_world;

const uint FAN[12] = uint[12](0u, 1u, 2u, 0u, 2u, 3u, 0u, 3u, 4u, 0u, 4u, 5u);
// The first and second axis (as a corner bit) of each path.
const uint AXIS[3] = uint[3](1u, 2u, 4u);

vec3 corner(uint c) {
    return vec3((c & 1u) != 0u ? B.box_hi.x : B.box_lo.x,
                (c & 2u) != 0u ? B.box_hi.y : B.box_lo.y,
                (c & 4u) != 0u ? B.box_hi.z : B.box_lo.z);
}

float depth_of(vec3 p) { return dot(p - P.eye.xyz, P.forward.xyz); }

// Where the plane at depth `d` meets the edge from corner `a` to the farther corner `b`. Every
// block that shares the edge computes it from the same two corners in the same order, so
// neighbouring polygons meet without cracks.
vec3 cut(vec3 a, vec3 b, float d) {
    float da = depth_of(a), db = depth_of(b);
    return db > da ? mix(a, b, clamp((d - da) / (db - da), 0.0, 1.0)) : a;
}

void main() {
    float d = P.slices.x - (B.tex_lo.w + float(gl_InstanceIndex) + P.slices.y) * P.slab.x;
    // The corner nearest the eye: the low side of each axis the view runs along, else the high.
    vec3 f3 = P.forward.xyz;
    uint front = (f3.x < 0.0 ? 1u : 0u) | (f3.y < 0.0 ? 2u : 0u) | (f3.z < 0.0 ? 4u : 0u);
    uint v = FAN[gl_VertexIndex];
    uint path = v / 2u;
    uint first = AXIS[path], second = AXIS[(path + 1u) % 3u];
    vec3 c0 = corner(front), c1 = corner(front ^ first), c2 = corner(front ^ first ^ second);
    vec3 c3 = corner(front ^ 7u);
    vec3 w = d < depth_of(c1) ? cut(c0, c1, d) : (d < depth_of(c2) ? cut(c1, c2, d) : cut(c2, c3, d));
    if ((v & 1u) != 0u) {
        // The edge between this path and the next: from the next path's first corner along this
        // path's first axis.
        vec3 e0 = corner(front ^ second), e1 = corner(front ^ second ^ first);
        if (depth_of(e0) <= d && d <= depth_of(e1)) w = cut(e0, e1, d);
    }
    v_world = w;
    v_index = (w - P.origin.xyz) / P.scale.xyz;
    gl_Position = P.view_proj * vec4(w, 1.0);
}
