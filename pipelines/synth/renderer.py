"""The rasteriser: moderngl on a headless EGL context (Mesa llvmpipe here, a GPU where there is one).

One pass per frame writes three attachments: linear radiance (float), view-space depth z
(float, perspective-correct from the vertex shader) and the object id (uint16). Two
programs share one shader source: ground tiles (per-fragment road / shoulder / verge
materials, markings) and objects, each compiled for day or night, so every fragment runs
only its own code (llvmpipe pays for every instruction of a program, branches included).
Textures are mipmapped (trilinear) with hand-made anisotropic filtering (``MAX_ANISO``
taps along the footprint's long axis; llvmpipe's own costs ~50× a tap) and a ground-scale
variation layer that breaks the repetition of the material tiles.

The presets render one sample per pixel (``msaa`` 1) and soften edges with a lens PSF in
:mod:`.photometry`: llvmpipe shades every sample, so 4× MSAA costs ~3× the frame. With
``msaa`` > 1 a second, full-screen pass resolves the samples on the GPU: radiance is their
mean, depth the harmonic mean of the covered samples' z (exact for a plane at the pixel
centre, because inverse depth is affine in the image) and the object id the largest id of
any sample (so every pixel a moving object touched is labelled). ``supersample`` > 1
additionally renders at that multiple and area-averages ``s×s`` blocks with the same rules.

Objects are culled to the view frustum one by one (one vectorised test over every object of
the nearby pieces), back faces are culled (every mesh is closed and wound one way), and
pieces are drawn front to back so that the depth test rejects hidden fragments early.

The GLSL sources are package data in ``shaders/`` (read by :func:`.gl.shader_source`, with the
projection and frustum); :mod:`.readback` brings a frame's buffers to output resolution.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

from .config import CameraConfig, CameraMount, Lighting, PhotometryConfig
from .gl import frustum_planes, projection_matrix, shader_source, uniform
from .meshes import VERTEX_ATTRS, VERTEX_FORMAT, object_macro_uv
from .readback import RenderOutput, read_back
from .scene import Piece, Scene
from .textures import TILE_METRES, Material
from .traffic import MESHES, moving_poses

if TYPE_CHECKING:  # for annotations only: moderngl itself is imported when a Renderer starts
    import moderngl


class Renderer:
    """Owns one EGL context; renders frames of a :class:`Scene` from camera poses."""

    def __init__(
        self,
        camera: CameraConfig,
        photometry: PhotometryConfig,
        textures: np.ndarray,
        threads: int | None = None,
        mount: CameraMount | None = None,
    ):
        if threads is not None:
            os.environ["LP_NUM_THREADS"] = str(int(threads))  # read by llvmpipe when the context starts
        import moderngl  # moderngl only when rendering; each (worker) process creates its own context

        self._mgl = moderngl
        self.camera, self.photo = camera, photometry
        self.mount = mount if mount is not None else CameraMount(camera.height_m)  # places the headlights
        self.K = camera.intrinsics()
        self.ss = int(camera.supersample)
        self.K_hi = self.K.scaled(self.ss) if self.ss > 1 else self.K
        # moderngl stubs type every **settings value as a dict; backend is a str (moderngl's own docs)
        self.ctx = moderngl.create_standalone_context(backend="egl")  # type: ignore[arg-type]
        night = "#define NIGHT\n" if photometry.lighting is Lighting.NIGHT else ""
        self.n_lamps = max(1, min(int(photometry.max_lamps), 16))  # street lamps lighting each frame
        aniso = {"tile": int(camera.ground_aniso), "object": int(camera.object_aniso)}
        vertex, fragment = shader_source("scene.vert"), shader_source("scene.frag")
        # one fragment source, specialised by defines after its #version line (see shaders/scene.frag.glsl)
        self.progs = {
            kind: self.ctx.program(
                vertex_shader=vertex,
                fragment_shader=fragment.replace(
                    "#version 330\n",
                    f"#version 330\n{night}#define MAX_ANISO {aniso[kind]}\n#define MACRO_LAYER {int(Material.MACRO)}\n"
                    f"#define NUM_LAMPS {self.n_lamps}\n" + ("#define GROUND\n" if kind == "tile" else ""),
                    1,
                ),
            )
            for kind in ("tile", "object")
        }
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
            self.resolve_prog = self.ctx.program(
                vertex_shader=shader_source("resolve.vert"), fragment_shader=shader_source("resolve.frag")
            )
            for i, name in enumerate(("u_col", "u_depth", "u_ids")):
                uniform(self.resolve_prog, name).value = 1 + i
            uniform(self.resolve_prog, "u_samples").value = self.msaa
            uniform(self.resolve_prog, "u_sky").value = float(photometry.sky)
            self.resolve_vao = self.ctx.vertex_array(self.resolve_prog, [])
        self._planes = frustum_planes(self.K_hi)  # at the render resolution
        self.proj = projection_matrix(self.K_hi, camera.near, camera.far)
        self._cache: dict[tuple, tuple] = {}
        self._object_vaos: dict[str, tuple] = {}
        self._keys: tuple[np.ndarray, list, list] | None = None  # (camera centre, tile keys, chunk keys)
        self._index: dict | None = None  # per-object culling arrays over the cached pieces
        self._set_static_uniforms()

    # ---------- set-up
    def _targets(self, size: tuple[int, int], samples: int):
        """Framebuffer with the three outputs (radiance f4, z f4, id u2) and a depth buffer."""
        cols: list[moderngl.Texture] | list[moderngl.Renderbuffer]
        if samples > 1:  # textures, so that the resolve pass can read every sample
            cols = [self.ctx.texture(size, 1, samples=samples, dtype=d) for d in ("f4", "f4", "u2")]
        else:
            cols = [self.ctx.renderbuffer(size, 1, dtype=d) for d in ("f4", "f4", "u2")]
        return self.ctx.framebuffer(cols, self.ctx.depth_renderbuffer(size, samples=samples if samples > 1 else 0))

    def _u(self, name: str, value) -> None:
        for prog in self.progs.values():
            if name in prog:
                uniform(prog, name).value = value

    def _mat(self, name: str, M: np.ndarray, kind: str | None = None) -> None:
        data = np.ascontiguousarray(M.T, dtype=np.float32).tobytes()
        for k, prog in self.progs.items():
            if kind in (None, k) and name in prog:
                uniform(prog, name).write(data)

    def _set_static_uniforms(self) -> None:
        ph = self.photo
        night = ph.lighting is Lighting.NIGHT
        self._u("u_tex", 0)
        self._u("u_sun_k", 0.0 if night else ph.sun)
        self._u("u_ambient", ph.ambient)
        self._u("u_sky", ph.sky)
        self._u("u_haze", ph.haze_distance)
        self._u("u_emit_gain", 4.0 if night else 0.9)
        self._u("u_head_k", ph.headlight)
        self._u("u_head_cos", float(np.cos(np.deg2rad(ph.headlight_cone_deg))))
        # headlights sit on the body, 0.7 m above the road: into the camera's axes through the mount
        h, Rm = self.mount.height_m, self.mount.rotation
        self._u("u_head_pos", [tuple(Rm.T @ (x, h - 0.7, 0.5)) for x in (-0.75, 0.75)])
        d = np.array([0.0, 0.06, 1.0])
        self._u("u_head_dir", tuple(Rm.T @ (d / np.linalg.norm(d))))
        self._mat("u_proj", self.proj)

    def set_ground(self, scene: Scene) -> None:
        prof = scene.profile
        road = scene.conf.layout.value == "road"
        mats = (
            (Material.ASPHALT, Material.PAVING, Material.GRASS)
            if road
            else (Material.PAVING, Material.GRAVEL, Material.GRASS)
        )
        for name, val in (
            ("u_road_lo", prof.road_lo),
            ("u_road_hi", prof.road_hi),
            ("u_shoulder", prof.shoulder),
            ("u_lane_w", prof.lane_width),
        ):
            self._u(name, float(val))
        self._u("u_lanes_left", prof.lanes_left)
        self._u("u_lanes_right", prof.lanes_right)
        self._u("u_markings", int(prof.markings))
        self._u("u_macro_k", float(scene.conf.ground_macro))
        self._u("u_object_macro", float(scene.conf.object_macro))
        self._u("u_tile_macro", float(TILE_METRES[Material.MACRO]))
        for key, m in zip(("road", "shoulder", "verge"), mats):
            self._u(f"u_mat_{key}", int(m))
            self._u(f"u_tile_{key}", float(TILE_METRES[m]))

    def _vao(self, vertices: np.ndarray, kind: str = "object"):
        vbo = self.ctx.buffer(np.ascontiguousarray(vertices, dtype=np.float32).tobytes())
        prog = self.progs[kind]
        # attributes a program does not read (the object shader ignores the ground uv) become padding
        fmt = " ".join(f if a in prog else f"{f[:-1]}x4" for f, a in zip(VERTEX_FORMAT.split(), VERTEX_ATTRS))
        vao = self.ctx.vertex_array(prog, [(vbo, fmt, *[a for a in VERTEX_ATTRS if a in prog])])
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
    def _visible(self, view: np.ndarray, centres: np.ndarray, radii: np.ndarray, radius: float) -> tuple:
        """Which spheres (world ``centres`` (P, 3), ``radii`` (P,)) touch the view, and their distances."""
        c = centres @ view[:3, :3].T + view[:3, 3]
        dist = np.linalg.norm(c, axis=1)
        ok = ((c @ self._planes.T) >= -radii[:, None]).all(1) & (dist - radii <= radius)
        return ok, dist

    def _piece_index(self, scene: Scene, keys: list[tuple]) -> dict:
        """Culling arrays over the objects of the pieces ``keys`` (built and cached on first use).

        ``centre`` (M, 3) world sphere centres, ``radius`` (M,), ``piece`` (M,) index into
        ``pieces`` (key, vao, origin), ``first``/``count`` (M,) vertex ranges; rebuilt only when
        the set of nearby pieces changes, so the per-frame cull is one vectorised test.
        """
        if self._index is not None and self._index["keys"] == keys:
            return self._index
        wanted = set(keys)
        for k in [k for k in self._cache if k not in wanted]:
            vbo, vao, _ = self._cache.pop(k)
            if vao is not None:
                vao.release()
                vbo.release()
        pieces: list[tuple[tuple, moderngl.VertexArray, np.ndarray]] = []  # (key, vao, origin)
        centre, radius, owner, first, count = [], [], [], [], []
        for k in keys:
            if k not in self._cache:
                piece: Piece = scene.build(k)
                vbo, vao = (
                    self._vao(piece.vertices, k[0] if k[0] == "tile" else "object")
                    if len(piece.vertices)
                    else (None, None)
                )
                self._cache[k] = (vbo, vao, piece)
            _, vao, piece = self._cache[k]
            if vao is None:
                continue
            owner.append(np.full(len(piece.radius), len(pieces)))
            pieces.append((k, vao, piece.origin))
            centre.append(piece.centre + piece.origin)
            radius.append(piece.radius)
            first.append(piece.first)
            count.append(piece.count)

        def cat(a, shape):
            return np.concatenate(a) if a else np.zeros(shape)

        self._index = {
            "keys": list(keys),
            "pieces": pieces,
            "centre": cat(centre, (0, 3)),
            "radius": cat(radius, 0),
            "piece": cat(owner, 0).astype(np.int64),
            "first": cat(first, 0).astype(np.int64),
            "count": cat(count, 0).astype(np.int64),
        }
        return self._index

    def render(self, scene: Scene, pose: np.ndarray, t: float, moving: bool = True) -> RenderOutput:
        """Render the scene from camera-to-world ``pose`` (4, 4) at time ``t`` s.

        Culled to the view frustum object by object (one vectorised test over every object of
        the nearby pieces), and drawn roughly front to back (moving objects, then roadside
        chunks, then ground tiles, each nearest first) so that the depth test rejects hidden
        fragments before they are shaded; consecutive visible objects of a piece are one draw.
        """
        mgl = self._mgl
        view = np.linalg.inv(pose)
        cam = pose[:3, 3]
        radius = scene.conf.view_radius
        chunks = scene.chunk_keys_near(cam, radius)
        tiles = scene.tile_keys_near(cam, radius)
        index = self._piece_index(scene, chunks + tiles)
        self.fbo.use()
        self.fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(mgl.DEPTH_TEST)
        # every mesh is closed and wound one way (meshes._pack): back faces cannot be seen, and
        # culling them before rasterisation saves ~10 % of a frame
        self.ctx.enable(mgl.CULL_FACE)
        self.ctx.cull_face = "back"
        self.tex.use(0)
        R_view = view[:3, :3]
        self._u("u_sun", tuple(R_view @ self._sun_world()))
        self._u("u_down", tuple(R_view @ np.array([0.0, 1.0, 0.0])))
        lamps = scene.lamps
        pos = np.full((self.n_lamps, 3), 1e6)  # empty slots: far away and switched off
        on = np.zeros(self.n_lamps)
        if len(lamps):
            # the n nearest lamps light the frame; each fades out as it nears the (n+1)-th lamp's
            # distance, so lighting is continuous in the camera pose (no pool pops on or off)
            dist = np.linalg.norm(lamps - cam, axis=1)
            order = np.argsort(dist, kind="stable")
            near = order[: self.n_lamps]
            cut = dist[order[self.n_lamps]] if len(order) > self.n_lamps else np.inf
            fade = max(float(self.photo.lamp_spacing), 1.0)
            pos[: len(near)] = (lamps[near] - cam) @ R_view.T
            on[: len(near)] = self.photo.lamp * np.clip((cut - dist[near]) / fade, 0.0, 1.0)
        for name, data in (("u_lamps", pos), ("u_lamp_on", on)):
            for prog in self.progs.values():
                if name in prog:
                    uniform(prog, name).write(data.astype(np.float32).tobytes())
        if moving:
            objs, T = moving_poses(scene.moving, scene.path, t)
            for o in objs:
                if o.kind not in self._object_vaos:
                    verts = object_macro_uv(MESHES[o.kind]())
                    piece = Piece.from_parts((o.kind,), np.zeros(3), [verts])
                    self._object_vaos[o.kind] = (*self._vao(verts), piece.centre[0], float(piece.radius[0]))
            if objs:
                local = np.array([self._object_vaos[o.kind][2] for o in objs])
                rad = np.array([self._object_vaos[o.kind][3] for o in objs])
                ok, dist = self._visible(view, np.einsum("kij,kj->ki", T[:, :3, :3], local) + T[:, :3, 3], rad, radius)
                for k in sorted(np.flatnonzero(ok), key=lambda k: (float(dist[k]), objs[k].oid)):
                    self._mat("u_mv", view @ T[k], "object")
                    self._u("u_id", objs[k].oid)
                    self._u("u_tone", objs[k].tone)
                    # a place of its own on the variation layer: two cars of one mesh never look alike
                    self._u(
                        "u_guv_off", tuple(float(x) for x in np.modf(objs[k].oid * np.array([0.618034, 0.414214]))[0])
                    )
                    self._object_vaos[objs[k].kind][1].render(mgl.TRIANGLES)
        self._u("u_id", 0)
        self._u("u_tone", 1.0)
        self._u("u_guv_off", (0.0, 0.0))
        if len(index["radius"]):
            ok, dist = self._visible(view, index["centre"], index["radius"], radius)
            idx = np.flatnonzero(ok)
            if len(idx):
                owner = index["piece"][idx]
                # runs of consecutive visible objects within one piece: one draw call each
                brk = np.flatnonzero((np.diff(idx) != 1) | (np.diff(owner) != 0)) + 1
                starts, ends = np.concatenate([[0], brk]), np.concatenate([brk, [len(idx)]]) - 1
                run_first = index["first"][idx[starts]]
                run_count = index["first"][idx[ends]] + index["count"][idx[ends]] - run_first
                near = np.full(len(index["pieces"]), np.inf)
                np.minimum.at(near, owner, dist[idx])
                runs: dict[int, list[tuple[int, int]]] = {}
                for p, f, c in zip(owner[starts].tolist(), run_first.tolist(), run_count.tolist()):
                    runs.setdefault(p, []).append((f, c))
                # chunks before tiles, each nearest first (ties by key)
                draw_order = sorted(
                    runs, key=lambda p: (index["pieces"][p][0][0] == "tile", float(near[p]), index["pieces"][p][0])
                )
                for p in draw_order:
                    key, vao, origin = index["pieces"][p]
                    M = np.eye(4)
                    M[:3, 3] = origin
                    self._mat("u_mv", view @ M, "tile" if key[0] == "tile" else "object")
                    for f, c in runs[p]:
                        vao.render(mgl.TRIANGLES, vertices=c, first=f)
        if self.msaa > 1:
            self.resolve_fbo.use()
            self.ctx.disable(mgl.DEPTH_TEST | mgl.CULL_FACE)
            for i, tex in enumerate(self.ms_textures):
                tex.use(1 + i)
            self.resolve_vao.render(mgl.TRIANGLES, vertices=3)
        return self._read()

    def _sun_world(self) -> np.ndarray:
        el, az = np.deg2rad(self.photo.sun_elevation_deg), np.deg2rad(self.photo.sun_azimuth_deg)
        return np.array([np.cos(el) * np.sin(az), -np.sin(el), np.cos(el) * np.cos(az)])

    def _read(self) -> RenderOutput:
        fbo = self.resolve_fbo if self.msaa > 1 else self.fbo
        return read_back(fbo, self.K_hi, self.ss, self.photo.sky)


__all__ = ["Renderer"]
