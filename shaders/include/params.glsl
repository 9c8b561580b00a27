// The parameter block shared by raycast.comp and projection.vert: src/gpu/optics_data.rs `Params`
// (std140). Define PARAMS_BINDING before including. It must be the stage's first uniform block
// (the lowest binding of one): lavapipe 22.3 crashes at dispatch when it is not.
layout(std140, binding = PARAMS_BINDING) uniform Params {
    vec4 eye; vec4 forward; vec4 right; vec4 up;
    vec4 scale; vec4 origin;
    vec4 clip_lo; vec4 clip_hi;
    vec4 background;
    vec4 light_dir; vec4 light_colour;
    vec4 cam;     // half height, near, far, aspect
    vec4 optics;  // tolerance, termination, depth cue
    vec4 shade;   // ambient, diffuse, specular, shininess
    vec4 shade2;  // opacity, range lo, range hi, min gradient
    uvec4 dims;   // samples of the whole volume
    uvec4 cells;
    uvec4 sample_lo;   // first uploaded sample
    uvec4 sample_dims; // uploaded block
    uvec4 counts; // tf points, splits, coarse regions per row (the ray caster), flags (1 persp, 2 accurate, 4 shading, 8 central differences, 16 test pattern)
    uvec4 size;
    mat4 view_proj; // world to Vulkan clip space (the raster methods)
} P;

// counts.w's mode bits (src/gpu/optics_data.rs `modes`), compiled in where a pipeline specialises constant 0 to them (the compute ray
// caster does: a CPU rasteriser such as lavapipe runs both sides of a branch it cannot prove
// uniform), else read from the block (all bits set: not specialised).
const uint MODE_PERSP = 1u, MODE_ACCURATE = 2u, MODE_SHADING = 4u, MODE_CENTRAL = 8u, MODE_PATTERN = 16u, MODE_PREINT = 32u;
layout(constant_id = 0) const uint MODES = 0xffffffffu;
bool mode(uint bit) { return MODES == 0xffffffffu ? (P.counts.w & bit) != 0u : (MODES & bit) != 0u; }
