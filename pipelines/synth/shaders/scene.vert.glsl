#version 330
// Vertex stage of both scene programs (ground tiles and objects): view-space position and normal
// for the lighting, view-space z for the depth output, uv and material passed through.
uniform mat4 u_mv;
uniform mat4 u_proj;
in vec3 in_pos; in vec3 in_nrm; in vec2 in_uv; in vec2 in_guv; in vec2 in_mat;
out vec3 v_pos; out vec3 v_nrm; out vec2 v_uv; out vec2 v_guv; flat out vec2 v_mat;
void main() {
    vec4 c = u_mv * vec4(in_pos, 1.0);
    v_pos = c.xyz;
    v_nrm = mat3(u_mv) * in_nrm;
    v_uv = in_uv; v_guv = in_guv; v_mat = in_mat;
    gl_Position = u_proj * c;
}
