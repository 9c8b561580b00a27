// The transfer function as optics.glsl reads it: src/gpu/optics_data.rs `TfBuffers` (std140), three
// uniform blocks at bindings TF_BINDING, TF_BINDING + 1 and TF_BINDING + 2 (define it before
// including). Uniform, not storage: the lanes of a CPU rasteriser load a uniform block at per-lane
// indices with one gather, a storage buffer with a loop over the lanes, and every segment reads the
// transfer function dozens of times.

const uint TF_POINTS_MAX = 1024u; // src/gpu/optics_data.rs TF_POINTS_MAX
const uint TF_SPLITS_MAX = 1028u; // src/gpu/optics_data.rs TF_SPLITS_MAX

// Breakpoints and split points four to a vector (std140 pads a float array to 16 bytes an entry).
layout(std140, binding = TF_BINDING) uniform TfX { vec4 tf_x4[TF_POINTS_MAX / 4u]; };
layout(std140, binding = TF_BINDING + 1) uniform TfRgba { vec4 tf_rgba4[TF_POINTS_MAX]; };
layout(std140, binding = TF_BINDING + 2) uniform Splits { vec4 splits4[TF_SPLITS_MAX / 4u]; };

// Indices are clamped into the blocks: the lanes of a CPU rasteriser that a branch has masked off
// still load, at whatever index they hold (`j - 1` of segment 0, say).
float tf_x(uint i) { i = min(i, TF_POINTS_MAX - 1u); return tf_x4[i >> 2u][i & 3u]; }
vec4 tf_rgba(uint i) { return tf_rgba4[min(i, TF_POINTS_MAX - 1u)]; }
float split_at(uint i) { i = min(i, TF_SPLITS_MAX - 1u); return splits4[i >> 2u][i & 3u]; }
