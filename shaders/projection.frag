#version 450
// Coherent projection: the colour integrated at the template's vertices, Gouraud-interpolated,
// premultiplied for back-to-front "over" blending.
layout(location = 0) in vec4 v_colour;
// Unused here (the preint variant reads them); declared so the interfaces match.
layout(location = 1) flat in vec4 v_c0123;
layout(location = 2) flat in vec4 v_c4567;
layout(location = 3) in vec3 v_front;
layout(location = 4) in vec3 v_back;
layout(location = 5) in vec4 v_extent_cue;
layout(location = 0) out vec4 o_colour;
void main() { o_colour = v_colour; }
