#version 450
// Test fragment stage for the driver: premultiplied colour, optionally modulated by a 3-D texture
// looked up through a 1-D colour table (size.w = 1), as the slicing method will do.
layout(push_constant) uniform Push { vec4 size; } pc;
layout(binding = 1) uniform sampler3D volume;
layout(binding = 2) uniform sampler1D lut;
layout(location = 0) in vec4 v_colour;
layout(location = 1) in vec3 v_tex;
layout(location = 0) out vec4 o_colour;
void main() {
    if (pc.size.w > 0.5) {
        float s = texture(volume, v_tex).r;
        o_colour = texture(lut, s);
    } else {
        o_colour = v_colour;
    }
}
