// A pre-integrated table (src/optics `preintegrated_table`: premultiplied colour and opacity of a
// segment of the table's length whose value runs linearly from `sf` to `sb`, both normalised to the
// data range) looked up for a segment `ratio` times as long: opacity scaled through the extinction,
// colour in proportion. Needs opacity.glsl.
vec4 preint_lookup(sampler2D table, float sf, float sb, float ratio) {
    float n = float(textureSize(table, 0).x);
    vec4 c = texture(table, (vec2(sf, sb) * (n - 1.0) + 0.5) / n);
    float a = ratio == 1.0 ? c.a : segment_opacity(extinction(c.a) * ratio);
    return vec4(c.a > 0.0 ? c.rgb * (a / c.a) : vec3(0.0), a);
}
