"""The rasteriser: moderngl on a headless EGL context (Mesa llvmpipe here, a GPU where there is one).

One pass per frame writes three attachments: linear radiance (float), view-space depth z
(float, perspective-correct from the vertex shader) and the object id (uint16), with
``msaa`` samples per pixel (default 4) for edge anti-aliasing, while mipmapped (trilinear)
textures keep the surfaces alias-free. A second, full-screen pass resolves the samples on
the GPU: radiance is their mean, depth the harmonic mean of the covered samples' z (exact
for a plane at the pixel centre, because inverse depth is affine in the image) and the
object id the largest id of any sample (so every pixel a moving object touched is
labelled). ``supersample`` > 1 additionally renders at that multiple and area-averages
``s×s`` blocks with the same rules (better anisotropic detail, ~3× the cost). Pieces are
culled to the view frustum object by object and drawn front to back.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import cv2
import numpy as np

from ..readers import CameraIntrinsics
from .config import CameraConfig, Lighting, PhotometryConfig
from .meshes import VERTEX_ATTRS, VERTEX_FORMAT, car_mesh
from .scene import MESHES, Piece, Scene
from .textures import TILE_METRES, Material

VERTEX_SHADER = """
#version 330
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
"""

FRAGMENT_SHADER = """
#version 330
uniform sampler2DArray u_tex;
uniform uint u_id;
uniform float u_tone;
uniform vec3 u_sun;          // direction towards the sun, view space
uniform float u_sun_k, u_ambient, u_sky, u_haze, u_emit_gain;
uniform int u_night;
uniform vec3 u_head_pos[2];  // headlights, view space
uniform vec3 u_head_dir;
uniform float u_head_k, u_head_cos;
uniform int u_n_lamps;
uniform vec3 u_lamps[16];
uniform vec3 u_down;         // world down in view space
uniform float u_lamp_k;
// ground profile in path coordinates
uniform float u_road_lo, u_road_hi, u_shoulder, u_lane_w;
uniform int u_lanes_left, u_lanes_right, u_markings;
uniform int u_mat_road, u_mat_shoulder, u_mat_verge;
uniform float u_tile_road, u_tile_shoulder, u_tile_verge;
in vec3 v_pos; in vec3 v_nrm; in vec2 v_uv; in vec2 v_guv; flat in vec2 v_mat;
layout(location = 0) out float o_col;
layout(location = 1) out float o_depth;
layout(location = 2) out uint o_id;

float band(float x, float lo, float hi, float aa) {  // antialiased indicator of lo < x < hi
    return clamp((x - lo) / aa + 0.5, 0.0, 1.0) * clamp((hi - x) / aa + 0.5, 0.0, 1.0);
}

float ground_albedo() {
    float s = v_uv.x, d = v_uv.y;
    float aa = max(fwidth(d), 1e-4);
    float road = band(d, u_road_lo, u_road_hi, aa);
    float sh = band(d, u_road_lo - u_shoulder, u_road_hi + u_shoulder, aa) * (1.0 - road);
    // sample only the materials that contribute (most fragments need one)
    // (gradients taken outside the branches keep the mip level defined everywhere)
    vec2 gx = dFdx(v_guv), gy = dFdy(v_guv);
    float a = 0.0;
    if (road > 0.0) a += road * textureGrad(u_tex, vec3(v_guv / u_tile_road, float(u_mat_road)),
                                            gx / u_tile_road, gy / u_tile_road).r;
    if (sh > 0.0) a += sh * textureGrad(u_tex, vec3(v_guv / u_tile_shoulder, float(u_mat_shoulder)),
                                        gx / u_tile_shoulder, gy / u_tile_shoulder).r;
    float rest = 1.0 - road - sh;
    if (rest > 0.0) a += rest * textureGrad(u_tex, vec3(v_guv / u_tile_verge, float(u_mat_verge)),
                                            gx / u_tile_verge, gy / u_tile_verge).r;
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

void main() {
    vec3 n = normalize(v_nrm);
    vec3 view = normalize(-v_pos);
    if (dot(n, view) < 0.0) n = -n;  // two-sided (signs, thin walls)
    float albedo = v_mat.x < 0.0 ? ground_albedo() : texture(u_tex, vec3(v_uv, v_mat.x)).r * u_tone;
    float dist = length(v_pos);
    float light;
    if (u_night == 0) {
        light = u_ambient + u_sun_k * max(dot(n, u_sun), 0.0);
    } else {
        light = u_ambient;
        for (int i = 0; i < 2; ++i) {
            vec3 L = u_head_pos[i] - v_pos;
            float dl = length(L);
            L /= dl;
            float cone = smoothstep(u_head_cos, mix(u_head_cos, 1.0, 0.5), dot(-L, u_head_dir));
            light += u_head_k * cone * max(dot(n, L), 0.0) / (dl * dl + 1.0);
        }
        for (int i = 0; i < u_n_lamps; ++i) {
            vec3 L = u_lamps[i] - v_pos;
            float dl = length(L);
            L /= dl;
            float cone = smoothstep(0.1, 0.6, dot(-L, u_down));
            light += u_lamp_k * cone * max(dot(n, L), 0.0) / (dl * dl + 1.0);
        }
    }
    float col = albedo * light;
    if (v_mat.y > 0.0) col = albedo * v_mat.y * u_emit_gain;
    float haze = 1.0 - exp(-dist / u_haze);
    o_col = mix(col, u_sky, haze);
    o_depth = v_pos.z;
    o_id = u_id;
}
"""


#: full-screen triangle for the MSAA resolve pass
RESOLVE_VERTEX = """
#version 330
void main() {
    vec2 p = vec2(float((gl_VertexID & 1) << 2) - 1.0, float((gl_VertexID & 2) << 1) - 1.0);
    gl_Position = vec4(p, 0.0, 1.0);
}
"""

#: per-pixel reduction of the samples, the same rules as the supersampling reduction in
#: ``Renderer._read``: radiance is the mean (sky samples count as sky), depth the harmonic
#: mean of the covered samples (0 where none is), the object id the largest of any sample
RESOLVE_FRAGMENT = """
#version 330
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
"""


def projection_matrix(K: CameraIntrinsics, near: float, far: float) -> np.ndarray:
    """(4, 4) clip-from-camera for KITTI camera axes and OpenCV pixel centres.

    Pixel (u, v) of the image lands on window pixel (u, v) of the read-back buffer: x right,
    and window row 0 (the first row ``glReadPixels`` returns) is image row 0.
    """
    W, H = K.width, K.height
    P = np.zeros((4, 4))
    P[0, 0] = 2 * K.fx / W
    P[0, 2] = 2 * (K.cx + 0.5) / W - 1
    P[1, 1] = 2 * K.fy / H
    P[1, 2] = 2 * (K.cy + 0.5) / H - 1
    P[2, 2] = (far + near) / (far - near)
    P[2, 3] = -2 * far * near / (far - near)
    P[3, 2] = 1.0
    return P


@dataclass
class RenderOutput:
    """One frame at output resolution: ``radiance`` (H, W) float32 linear, ``depth`` (H, W) float32
    metres (z, 0 = sky), ``object_id`` (H, W) uint16."""

    radiance: np.ndarray
    depth: np.ndarray
    object_id: np.ndarray


class Renderer:
    """Owns one EGL context; renders frames of a :class:`Scene` from camera poses."""

    def __init__(self, camera: CameraConfig, photometry: PhotometryConfig, textures: np.ndarray,
                 threads: int | None = None):
        if threads is not None:
            os.environ["LP_NUM_THREADS"] = str(int(threads))  # read by llvmpipe when the context starts
        import moderngl  # imported here: a worker process creates its own context

        self._mgl = moderngl
        self.camera, self.photo = camera, photometry
        self.K = camera.intrinsics()
        self.ss = int(camera.supersample)
        self.K_hi = self.K.scaled(self.ss) if self.ss > 1 else self.K
        self.ctx = moderngl.create_standalone_context(backend="egl")
        self.prog = self.ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=FRAGMENT_SHADER)
        L, S = textures.shape[0], textures.shape[1]
        self.tex = self.ctx.texture_array((S, S, L), 1, np.ascontiguousarray(textures).tobytes())
        self.tex.build_mipmaps()
        self.tex.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self.tex.repeat_x = self.tex.repeat_y = True
        size = (self.K_hi.width, self.K_hi.height)
        self.msaa = int(camera.msaa)
        self.fbo = self._targets(size, self.msaa)
        if self.msaa > 1:
            self.ms_textures = self.fbo.color_attachments
            self.resolve_fbo = self._targets(size, 1)
            self.resolve_prog = self.ctx.program(vertex_shader=RESOLVE_VERTEX, fragment_shader=RESOLVE_FRAGMENT)
            for i, name in enumerate(("u_col", "u_depth", "u_ids")):
                self.resolve_prog[name].value = 1 + i
            self.resolve_prog["u_samples"].value = self.msaa
            self.resolve_prog["u_sky"].value = float(photometry.sky)
            self.resolve_vao = self.ctx.vertex_array(self.resolve_prog, [])
        self._planes = self._frustum()
        self.proj = projection_matrix(self.K_hi, camera.near, camera.far)
        self._cache: dict[tuple, tuple] = {}
        self._object_vaos: dict[str, tuple] = {}
        self._set_static_uniforms()

    # ---------- set-up
    def _targets(self, size: tuple[int, int], samples: int):
        """Framebuffer with the three outputs (radiance f4, z f4, id u2) and a depth buffer."""
        if samples > 1:  # textures, so that the resolve pass can read every sample
            cols = [self.ctx.texture(size, 1, samples=samples, dtype=d) for d in ("f4", "f4", "u2")]
        else:
            cols = [self.ctx.renderbuffer(size, 1, dtype=d) for d in ("f4", "f4", "u2")]
        return self.ctx.framebuffer(cols, self.ctx.depth_renderbuffer(size, samples=samples if samples > 1 else 0))

    def _u(self, name: str, value) -> None:
        if name in self.prog:
            self.prog[name].value = value

    def _mat(self, name: str, M: np.ndarray) -> None:
        self.prog[name].write(np.ascontiguousarray(M.T, dtype=np.float32).tobytes())

    def _set_static_uniforms(self) -> None:
        ph = self.photo
        night = ph.lighting is Lighting.NIGHT
        self._u("u_tex", 0)
        self._u("u_sun_k", 0.0 if night else ph.sun)
        self._u("u_ambient", ph.ambient)
        self._u("u_sky", ph.sky)
        self._u("u_haze", ph.haze_distance)
        self._u("u_night", int(night))
        self._u("u_emit_gain", 4.0 if night else 0.9)
        self._u("u_head_k", ph.headlight)
        self._u("u_head_cos", float(np.cos(np.deg2rad(ph.headlight_cone_deg))))
        self._u("u_lamp_k", ph.lamp)
        h = self.camera.height_m
        self._u("u_head_pos", [(-0.75, h - 0.7, 0.5), (0.75, h - 0.7, 0.5)])
        d = np.array([0.0, 0.06, 1.0])
        self._u("u_head_dir", tuple(d / np.linalg.norm(d)))
        self._mat("u_proj", self.proj)

    def set_ground(self, scene: Scene) -> None:
        prof = scene.profile
        road = scene.conf.layout.value == "road"
        mats = (Material.ASPHALT, Material.PAVING, Material.GRASS) if road else \
               (Material.PAVING, Material.GRAVEL, Material.GRASS)
        for name, val in (("u_road_lo", prof.road_lo), ("u_road_hi", prof.road_hi), ("u_shoulder", prof.shoulder),
                          ("u_lane_w", prof.lane_width)):
            self._u(name, float(val))
        self._u("u_lanes_left", prof.lanes_left)
        self._u("u_lanes_right", prof.lanes_right)
        self._u("u_markings", int(prof.markings))
        for key, m in zip(("road", "shoulder", "verge"), mats):
            self._u(f"u_mat_{key}", int(m))
            self._u(f"u_tile_{key}", float(TILE_METRES[m]))

    def _vao(self, vertices: np.ndarray):
        vbo = self.ctx.buffer(np.ascontiguousarray(vertices, dtype=np.float32).tobytes())
        vao = self.ctx.vertex_array(self.prog, [(vbo, VERTEX_FORMAT, *VERTEX_ATTRS)])
        return vbo, vao

    def release(self) -> None:
        for vbo, vao, *_ in list(self._cache.values()) + list(self._object_vaos.values()):
            if vao is not None:
                vao.release()
                vbo.release()
        self._cache.clear()
        self._object_vaos.clear()
        self.ctx.release()

    # ---------- frames
    def _frustum(self) -> np.ndarray:
        """(5, 3) inward unit normals of the view frustum's planes through the camera centre
        (left, right, top, bottom, near) in camera axes; a sphere (c, r) is outside if n·c < −r."""
        K = self.K_hi
        aL, aR = (K.cx + 0.5) / K.fx, (K.width - K.cx) / K.fx
        aT, aB = (K.cy + 0.5) / K.fy, (K.height - K.cy) / K.fy
        n = np.array([[1, 0, aL], [-1, 0, aR], [0, 1, aT], [0, -1, aB], [0, 0, 1.0]])
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def _visible(self, view: np.ndarray, centres: np.ndarray, radii: np.ndarray, radius: float) -> tuple:
        """Which spheres (world ``centres`` (P, 3), ``radii`` (P,)) touch the view, and their distances."""
        c = centres @ view[:3, :3].T + view[:3, 3]
        dist = np.linalg.norm(c, axis=1)
        ok = ((c @ self._planes.T) >= -radii[:, None]).all(1) & (dist - radii <= radius)
        return ok, dist

    def render(self, scene: Scene, pose: np.ndarray, t: float, moving: bool = True) -> RenderOutput:
        """Render the scene from camera-to-world ``pose`` (4, 4) at time ``t`` s.

        Culled to the view frustum object by object, and drawn roughly front to back (moving
        objects, then roadside chunks, then ground tiles, each nearest first) so that the
        depth test rejects hidden fragments before they are shaded.
        """
        mgl = self._mgl
        view = np.linalg.inv(pose)
        cam = pose[:3, 3]
        radius = scene.conf.view_radius
        tiles = scene.tile_keys_near(cam, radius)
        chunks = scene.chunk_keys_near(cam, radius)
        wanted = set(tiles) | set(chunks)
        for k in [k for k in self._cache if k not in wanted]:
            vbo, vao, _ = self._cache.pop(k)
            if vao is not None:
                vao.release()
                vbo.release()
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(mgl.DEPTH_TEST)
        self.ctx.disable(mgl.CULL_FACE)
        self.tex.use(0)
        R_view = view[:3, :3]
        self._u("u_sun", tuple(R_view @ self._sun_world()))
        self._u("u_down", tuple(R_view @ np.array([0.0, 1.0, 0.0])))
        lamps = scene.lamps
        if len(lamps):
            dist = np.linalg.norm(lamps - cam, axis=1)
            near = lamps[np.argsort(dist, kind="stable")[: min(self.photo.max_lamps, 16)]]
            lv = (near - cam) @ R_view.T
            self._u("u_n_lamps", len(lv))
            self.prog["u_lamps"].write(np.pad(lv, ((0, 16 - len(lv)), (0, 0))).astype(np.float32).tobytes())
        else:
            self._u("u_n_lamps", 0)
        if moving:
            draws = []
            for obj in scene.moving:
                T = obj.pose(scene.path, t)
                if T is None:
                    continue
                if obj.kind not in self._object_vaos:
                    verts = MESHES[obj.kind]()
                    piece = Piece.from_parts((obj.kind,), np.zeros(3), [verts])
                    self._object_vaos[obj.kind] = (*self._vao(verts), piece.centre[0], float(piece.radius[0]))
                _, vao, centre, rad = self._object_vaos[obj.kind]
                ok, dist = self._visible(view, (T[:3, :3] @ centre + T[:3, 3])[None], np.array([rad]), radius)
                if ok[0]:
                    draws.append((float(dist[0]), obj.oid, T, obj, vao))
            for _, _, T, obj, vao in sorted(draws, key=lambda d: d[:2]):
                self._mat("u_mv", view @ T)
                self._u("u_id", obj.oid)
                self._u("u_tone", obj.tone)
                vao.render(mgl.TRIANGLES)
        self._u("u_id", 0)
        self._u("u_tone", 1.0)
        for keys in (chunks, tiles):
            draws = []
            for k in keys:
                if k not in self._cache:
                    piece: Piece = scene.build(k)
                    vbo, vao = self._vao(piece.vertices) if len(piece.vertices) else (None, None)
                    self._cache[k] = (vbo, vao, piece)
                _, vao, piece = self._cache[k]
                if vao is None:
                    continue
                ok, dist = self._visible(view, piece.centre + piece.origin, piece.radius, radius)
                if ok.any():
                    draws.append((float(dist[ok].min()), k, vao, piece, ok))
            for _, _, vao, piece, ok in sorted(draws, key=lambda d: d[:2]):
                M = np.eye(4)
                M[:3, 3] = piece.origin
                self._mat("u_mv", view @ M)
                # one draw call per run of consecutive visible objects
                idx = np.flatnonzero(ok)
                breaks = np.flatnonzero(np.diff(idx) != 1) + 1
                for run in np.split(idx, breaks):
                    first = int(piece.first[run[0]])
                    count = int(piece.first[run[-1]] + piece.count[run[-1]]) - first
                    vao.render(mgl.TRIANGLES, vertices=count, first=first)
        if self.msaa > 1:
            self.resolve_fbo.use()
            self.ctx.disable(mgl.DEPTH_TEST)
            for i, tex in enumerate(self.ms_textures):
                tex.use(1 + i)
            self.resolve_vao.render(mgl.TRIANGLES, vertices=3)
        return self._read()

    def _sun_world(self) -> np.ndarray:
        el, az = np.deg2rad(self.photo.sun_elevation_deg), np.deg2rad(self.photo.sun_azimuth_deg)
        return np.array([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)])

    def _read(self) -> RenderOutput:
        W, H = self.K_hi.width, self.K_hi.height
        fbo = self.resolve_fbo if self.msaa > 1 else self.fbo
        col = np.frombuffer(fbo.read(components=1, attachment=0, dtype="f4"), np.float32).reshape(H, W)
        z = np.frombuffer(fbo.read(components=1, attachment=1, dtype="f4"), np.float32).reshape(H, W)
        ids = np.frombuffer(fbo.read(components=1, attachment=2, dtype="u2"), np.uint16).reshape(H, W)
        sky = z <= 0
        col = np.where(sky, np.float32(self.photo.sky), col)
        s = self.ss
        if s == 1:
            return RenderOutput(col.copy(), np.where(sky, 0, z).astype(np.float32), ids.copy())
        h, w = H // s, W // s
        # an exact integer factor makes INTER_AREA a plain block mean
        radiance = cv2.resize(col, (w, h), interpolation=cv2.INTER_AREA)
        geo = (~sky).astype(np.float32)
        inv = np.where(sky, np.float32(0), np.float32(1) / np.where(sky, np.float32(1), z))
        inv_mean = cv2.resize(inv, (w, h), interpolation=cv2.INTER_AREA)
        share = cv2.resize(geo, (w, h), interpolation=cv2.INTER_AREA)
        has = share > 0
        depth = np.where(has, share / np.where(has, inv_mean, 1), 0).astype(np.float32)
        object_id = ids[0::s, 0::s].copy()
        for i in range(s):
            for j in range(s):
                np.maximum(object_id, ids[i::s, j::s], out=object_id)
        return RenderOutput(radiance, depth, object_id)


__all__ = ["Renderer", "RenderOutput", "projection_matrix", "car_mesh"]
