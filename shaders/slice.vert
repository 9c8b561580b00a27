#version 450
// 3-D texture slicing: slice polygons (built on the CPU, world space) placed with the camera's
// view-projection matrix, passing on sample-index coordinates for the texture lookup.
layout(std430, binding = 0) readonly buffer Verts { vec4 pos[]; };
layout(std140, binding = 1) uniform Params {
    mat4 view_proj;
    vec4 origin;   // world position of sample index 0
    vec4 scale;    // world units per index step
    vec4 eye;      // eye (perspective) or image-plane centre (orthographic)
    vec4 forward;
    vec4 slab;     // x: slice spacing (voxel units), y: 1 / table size (preint), z: table size
    uvec4 mode;    // x: perspective (the classification is slice.frag's specialization constant)
    vec4 box_lo;
    vec4 box_hi;
} P;
layout(location = 0) out vec3 v_index;
layout(location = 1) out vec3 v_world;
void main() {
    vec3 w = pos[gl_VertexIndex].xyz;
    v_world = w;
    v_index = (w - P.origin.xyz) / P.scale.xyz;
    gl_Position = P.view_proj * vec4(w, 1.0);
}
