#version 330
// Fragment stage of the scene. The renderer compiles it twice, with GROUND defined (ground tiles)
// and without (objects), and with NIGHT defined for night lighting, so each program carries
// only the code its fragments run; it also defines MAX_ANISO, MACRO_LAYER and NUM_LAMPS
// (inserted after the #version line).
uniform sampler2DArray u_tex;
uniform uint u_id;
uniform float u_tone;
uniform vec3 u_sun;          // direction towards the sun, view space
uniform float u_sun_k, u_ambient, u_sky, u_haze, u_emit_gain;
uniform vec3 u_head_pos[2];  // headlights, view space
uniform vec3 u_head_dir;
uniform float u_head_k, u_head_cos;
uniform vec3 u_lamps[NUM_LAMPS];
uniform float u_lamp_on[NUM_LAMPS];  // lamp intensity per slot, 0 where there is no lamp
uniform vec3 u_down;         // world down in view space
// ground profile in path coordinates
uniform float u_road_lo, u_road_hi, u_shoulder, u_lane_w;
uniform int u_lanes_left, u_lanes_right, u_markings;
uniform int u_mat_road, u_mat_shoulder, u_mat_verge;
uniform float u_tile_road, u_tile_shoulder, u_tile_verge;
uniform float u_macro_k, u_tile_macro, u_object_macro;
uniform vec2 u_guv_off;  // where a moving object samples the variation layer (0 for static pieces)
in vec3 v_pos; in vec3 v_nrm; in vec2 v_uv; in vec2 v_guv; flat in vec2 v_mat;
layout(location = 0) out float o_col;
layout(location = 1) out float o_depth;
layout(location = 2) out uint o_id;

float band(float x, float lo, float hi, float aa) {  // antialiased indicator of lo < x < hi
    return clamp((x - lo) / aa + 0.5, 0.0, 1.0) * clamp((hi - x) / aa + 0.5, 0.0, 1.0);
}

// Anisotropic filtering by hand: up to MAX_ANISO trilinear taps spread along the footprint's
// long axis, each at the mip level of its short axis (llvmpipe's own anisotropic filtering
// costs ~50x a trilinear fetch). Surfaces seen at grazing angles (the ground, facades along
// the road) keep their detail instead of blurring to the mip level of the long axis.
float tex_aniso(float layer, vec2 uv, vec2 gx, vec2 gy) {
    float lx = dot(gx, gx), ly = dot(gy, gy);
    vec2 gmaj = lx > ly ? gx : gy;
    vec2 gmin = lx > ly ? gy : gx;
    float ratio = sqrt(max(lx, ly) / max(min(lx, ly), 1e-12));
    int n = int(clamp(ceil(ratio - 0.01), 1.0, float(MAX_ANISO)));
    vec2 st = gmaj / float(n);
    float acc = 0.0;
    for (int k = 0; k < n; ++k)
        acc += textureGrad(u_tex, vec3(uv + st * (float(k) + 0.5 - 0.5 * float(n)), layer), st, gmin).r;
    return acc / float(n);
}

#ifdef GROUND
float ground_albedo() {
    float s = v_uv.x, d = v_uv.y;
    float aa = max(fwidth(d), 1e-4);
    float road = band(d, u_road_lo, u_road_hi, aa);
    float sh = band(d, u_road_lo - u_shoulder, u_road_hi + u_shoulder, aa) * (1.0 - road);
    // sample only the materials that contribute (most fragments need one)
    // (gradients taken outside the branches keep the mip level defined everywhere)
    vec2 gx = dFdx(v_guv), gy = dFdy(v_guv);
    float a = 0.0;
    if (road > 0.0) a += road * tex_aniso(float(u_mat_road), v_guv / u_tile_road, gx / u_tile_road,
                                          gy / u_tile_road);
    if (sh > 0.0) a += sh * tex_aniso(float(u_mat_shoulder), v_guv / u_tile_shoulder, gx / u_tile_shoulder,
                                      gy / u_tile_shoulder);
    float rest = 1.0 - road - sh;
    if (rest > 0.0) a += rest * tex_aniso(float(u_mat_verge), v_guv / u_tile_verge, gx / u_tile_verge,
                                          gy / u_tile_verge);
    // ground-scale variation: smooth (one trilinear tap) and incommensurate with the material tiles
    if (u_macro_k > 0.0)
        a *= 1.0 + u_macro_k * (2.0 * textureGrad(u_tex, vec3(v_guv / u_tile_macro, float(MACRO_LAYER)),
                                                  gx / u_tile_macro, gy / u_tile_macro).r - 1.0);
    if (u_markings == 1 && road > 0.0 || u_markings == 1 && sh > 0.0) {
        float w = 0.15;
        float aas = max(fwidth(s), 1e-4);
        float paint = band(d, u_road_lo + 0.2, u_road_lo + 0.2 + w, aa)
                    + band(d, u_road_hi - 0.2 - w, u_road_hi - 0.2, aa);
        float dash = band(fract(s / 12.0) * 12.0, 0.0, 3.0, aas);
        for (int k = 1; k <= u_lanes_left; ++k) {
            float c = 0.5 * u_lane_w - float(k) * u_lane_w;
            paint += band(d, c - w / 2.0, c + w / 2.0, aa) * dash;
        }
        for (int k = 0; k < u_lanes_right; ++k) {
            float c = 0.5 * u_lane_w + float(k) * u_lane_w;
            paint += band(d, c - w / 2.0, c + w / 2.0, aa) * dash;
        }
        a = mix(a, 0.85, clamp(paint, 0.0, 1.0) * road);
        // kerb: a darker line where the road meets the shoulder
        float kerb = band(d, u_road_lo - 0.2, u_road_lo, aa) + band(d, u_road_hi, u_road_hi + 0.2, aa);
        a = mix(a, 0.65, clamp(kerb, 0.0, 1.0));
    }
    return a;
}
#endif

void main() {
    vec3 n = normalize(v_nrm);
    vec3 view = normalize(-v_pos);
    if (dot(n, view) < 0.0) n = -n;  // two-sided (signs, thin walls)
#ifdef GROUND
    float albedo = ground_albedo();
#else
    float albedo = (MAX_ANISO > 1 ? tex_aniso(v_mat.x, v_uv, dFdx(v_uv), dFdy(v_uv))
                                  : texture(u_tex, vec3(v_uv, v_mat.x)).r) * u_tone;
    // per-object variation (weathering, dirt, light and dark leaves): no two objects look alike
    if (u_object_macro > 0.0)
        albedo *= 1.0 + u_object_macro * (2.0 * texture(u_tex, vec3(v_guv + u_guv_off, float(MACRO_LAYER))).r - 1.0);
#endif
    float dist = length(v_pos);
    float light;
#ifndef NIGHT
    light = u_ambient + u_sun_k * max(dot(n, u_sun), 0.0);
#else
    {
        light = u_ambient;
        for (int i = 0; i < 2; ++i) {
            vec3 L = u_head_pos[i] - v_pos;
            float d2 = dot(L, L);
            L *= inversesqrt(d2);
            float cone = smoothstep(u_head_cos, mix(u_head_cos, 1.0, 0.5), dot(-L, u_head_dir));
            light += u_head_k * cone * max(dot(n, L), 0.0) / (d2 + 1.0);
        }
        // a compile-time trip count (empty slots have u_lamp_on 0): llvmpipe runs every iteration
        // of a loop whatever its bound, so the bound is what costs (~0.8 ms a lamp at 620x188)
        for (int i = 0; i < NUM_LAMPS; ++i) {
            vec3 L = u_lamps[i] - v_pos;
            float d2 = dot(L, L);
            L *= inversesqrt(d2);
            float cone = smoothstep(0.1, 0.6, dot(-L, u_down));
            light += u_lamp_on[i] * cone * max(dot(n, L), 0.0) / (d2 + 1.0);
        }
    }
#endif
    float col = albedo * light;
    if (v_mat.y > 0.0) col = albedo * v_mat.y * u_emit_gain;
    float haze = 1.0 - exp(-dist / u_haze);
    o_col = mix(col, u_sky, haze);
    o_depth = v_pos.z;
    o_id = u_id;
}
