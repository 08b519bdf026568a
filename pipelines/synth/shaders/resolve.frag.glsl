#version 330
// Per-pixel reduction of the samples, the same rules as the supersampling reduction in
// Renderer._read: radiance is the mean (sky samples count as sky), depth the harmonic
// mean of the covered samples (0 where none is), the object id the largest of any sample.
uniform sampler2DMS u_col;
uniform sampler2DMS u_depth;
uniform usampler2DMS u_ids;
uniform int u_samples;
uniform float u_sky;
layout(location = 0) out float o_col;
layout(location = 1) out float o_depth;
layout(location = 2) out uint o_id;
void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    float col = 0.0, inv = 0.0, share = 0.0;
    uint id = 0u;
    for (int k = 0; k < u_samples; ++k) {
        float z = texelFetch(u_depth, p, k).r;
        bool geo = z > 0.0;
        col += geo ? texelFetch(u_col, p, k).r : u_sky;
        inv += geo ? 1.0 / z : 0.0;
        share += geo ? 1.0 : 0.0;
        id = max(id, texelFetch(u_ids, p, k).r);
    }
    o_col = col / float(u_samples);
    o_depth = share > 0.0 ? share / inv : 0.0;
    o_id = id;
}
