#version 450
// Coherent projection: the colour integrated at the template's vertices, Gouraud-interpolated,
// premultiplied for back-to-front "over" blending.
layout(location = 0) in vec4 v_colour;
layout(location = 1) in vec4 v_segment; // unused here: the preint variant reads it
layout(location = 0) out vec4 o_colour;
void main() { o_colour = v_colour; }
