"""Offscreen MuJoCo rendering of sampled scenes, with labels from segmentation.

Design (measured, see the issue note): building and compiling a MuJoCo model and
a new render context per scene costs about as much as rendering it, so a
`SceneRenderer` compiles ONE model when it starts and never recompiles:

- every (asset, size) mesh, every texture and material is in that model once;
- the model has `slots` free bodies with `parts` mesh geoms each. To show a scene,
  slot i takes object i: its geoms get the asset's mesh ids, poses, bounding
  volumes, color and material, its body the asset's mass and inertia, all copied
  from a "library" model compiled once with one body per (asset, size). Unused
  geoms and slots are hidden (geom group 5, not rendered) and do not collide;
- table material, light and camera are model fields set per scene.

Per scene this leaves: copy slot fields, settle (`mj_step`), one RGB + depth render
and one segmentation render (ids of geoms, mapped to objects), then labels: tight
visible box, distance-transform-maximum point, visible pixel count, settled pose.
MuJoCo picks its GL backend when it is first imported: this module sets
`MUJOCO_GL` (unless already set) to `egl`, or `osmesa` where no EGL library is
installed, before importing it (and imports triton first where it is installed,
see below); gcmp modules import mujoco only through here.
One renderer per process; with multiprocessing use the `spawn` context (a forked
EGL context deadlocks).
"""

from __future__ import annotations

import ctypes.util
import importlib.util
import math
import os
from dataclasses import dataclass, field

if "MUJOCO_GL" not in os.environ:
    os.environ["MUJOCO_GL"] = "egl" if ctypes.util.find_library("EGL") else "osmesa"
if importlib.util.find_spec("triton") is not None:
    # triton (imported lazily by torch and transformers) crashes when it is first imported
    # while an EGL context exists; importing it before any context is made avoids that.
    import triton  # noqa: E402, F401

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from gcmp.config import config_error  # noqa: E402
from gcmp.data_gen import camera as camlib  # noqa: E402
from gcmp.data_gen.catalogue import PLAIN, Catalogue  # noqa: E402
from gcmp.data_gen.scene import SceneSpec  # noqa: E402
from gcmp.data_gen.scene_graph import Camera, SceneGraph, SceneObject  # noqa: E402
from gcmp.data_gen.textures import object_texture, tinted_texture  # noqa: E402
from gcmp.errors import GcmpError  # noqa: E402

_HIDDEN_GROUP = 5  # geom group switched off in the render options
_TIMESTEP = 0.002
_DENSITY = 600.0  # kg/m^3, plastic-like: masses only matter for settling


@dataclass
class RenderConfig:
    """Image size and render quality.

    Args:
        width: image width in pixels.
        height: image height in pixels.
        shadow_size: shadow map size in pixels (0 disables shadows).
        msaa_samples: multisample anti-aliasing samples of the offscreen buffer.
        min_visible_pixels: objects with fewer visible pixels are not referable.
        store_masks: return the per-object visible masks (`RenderedScene.masks`).
        slots: object slots the model starts with (grows when a scene has more).
    """

    width: int = 224
    height: int = 224
    shadow_size: int = 2048
    msaa_samples: int = 4
    min_visible_pixels: int = 50
    store_masks: bool = True
    slots: int = 10

    def validate(self) -> None:
        if not (8 <= self.width <= 4096 and 8 <= self.height <= 4096):
            raise config_error("render.width", f"image size {self.width}x{self.height} must lie in [8, 4096]")
        if self.shadow_size < 0:
            raise config_error("render.shadow_size", "must be >= 0")
        if self.msaa_samples not in (0, 1, 2, 4, 8, 16):
            raise config_error("render.msaa_samples", "must be one of 0, 1, 2, 4, 8, 16")
        if self.min_visible_pixels < 1:
            raise config_error("render.min_visible_pixels", "must be at least 1")
        if self.slots < 1:
            raise config_error("render.slots", "must be at least 1")


@dataclass
class RenderedScene:
    """One rendered scene: pixels, per-object masks and the scene graph with labels."""

    image: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres along the optical axis
    masks: list[np.ndarray]  # (H, W) bool per object (empty when store_masks is off)
    graph: SceneGraph
    meta: dict = field(default_factory=dict)


def segment_ids(scn: mujoco.MjvScene, seg: np.ndarray, geom_object: np.ndarray) -> np.ndarray:
    """Object id per pixel (-1 = none, top row first) from a segmentation read-back.

    Segmentation colors encode (scene geom index + 1); `geom_object` maps model geom
    ids to object ids (-1 for geoms that are not objects).
    """
    lut = np.full(scn.ngeom + 1, -1, np.int32)
    for k in range(scn.ngeom):
        g = scn.geoms[k]
        if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.segid >= 0:
            lut[g.segid + 1] = geom_object[g.objid]
    code = seg.astype(np.int32)
    ids = lut[np.minimum(code[..., 0] | (code[..., 1] << 8) | (code[..., 2] << 16), scn.ngeom)]
    return np.flipud(ids)


def linear_depth(model: mujoco.MjModel, zbuffer: np.ndarray) -> np.ndarray:
    """Metres along the optical axis (top row first) from an OpenGL depth read-back."""
    near = model.vis.map.znear * model.stat.extent
    far = model.vis.map.zfar * model.stat.extent
    depth = near / (1.0 - zbuffer.astype(np.float64) * (1.0 - near / far))
    return np.flipud(depth).astype(np.float32)


def draw_frame(model: mujoco.MjModel, data: mujoco.MjData, option: mujoco.MjvOption, camera: mujoco.MjvCamera,
               scene: mujoco.MjvScene, context: mujoco.MjrContext, rect: mujoco.MjrRect,
               buffers: tuple[np.ndarray, np.ndarray, np.ndarray], geom_object: np.ndarray,
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(RGB image, depth in metres, object id per pixel) of one view, top row first.

    One color + depth pass, then one segmentation pass into the reused `buffers`
    (rgb uint8 HxWx3, depth float32 HxW, seg uint8 HxWx3); the GL context must be current.
    """
    rgb, zbuffer, seg = buffers
    mujoco.mjv_updateScene(model, data, option, None, camera, mujoco.mjtCatBit.mjCAT_ALL, scene)
    mujoco.mjr_render(rect, scene, context)
    mujoco.mjr_readPixels(rgb, zbuffer, rect, context)
    scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 1
    scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 1
    try:
        mujoco.mjr_render(rect, scene, context)
        mujoco.mjr_readPixels(seg, None, rect, context)
    finally:
        scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0
    return np.flipud(rgb).copy(), linear_depth(model, zbuffer), segment_ids(scene, seg, geom_object)


def free_contexts(gl, context) -> None:
    """Free an MjrContext and the GL context it lives in (either may be None)."""
    if gl is not None:
        gl.make_current()
        if context is not None:
            context.free()
        gl.free()


def mask_labels(mask: np.ndarray) -> tuple[tuple[float, float, float, float] | None, tuple[float, float] | None, int]:
    """(tight box at pixel edges, distance-transform-maximum point at a pixel centre, pixel count).

    Box and point are None for an empty mask.
    """
    count = int(mask.sum())
    if not count:
        return None, None, 0
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
    crop = np.pad(mask[r0:r1, c0:c1].astype(np.uint8), 1)
    dist = cv2.distanceTransform(crop, cv2.DIST_L2, 5)
    r, c = np.unravel_index(int(np.argmax(dist)), dist.shape)
    return (float(c0), float(r0), float(c1), float(r1)), (float(c0 + c - 1) + 0.5, float(r0 + r - 1) + 0.5), count


@dataclass(frozen=True)
class _Prototype:
    """What slot geoms and bodies copy to show one (asset, size)."""

    mesh_ids: np.ndarray  # (P,) int
    colors: tuple  # (P,) None = sampled color, else a fixed color name
    geom_pos: np.ndarray  # (P, 3)
    geom_quat: np.ndarray  # (P, 4)
    geom_size: np.ndarray  # (P, 3)
    geom_rbound: np.ndarray  # (P,)
    geom_aabb: np.ndarray  # (P, 6)
    mass: float
    inertia: np.ndarray  # (3,)
    ipos: np.ndarray  # (3,)
    iquat: np.ndarray  # (4,)
    height: float


def _key(asset: str, size: str) -> str:
    return f"{asset}@{size}"


def _add_assets(spec: mujoco.MjSpec, catalogue: Catalogue) -> dict[str, list[tuple[str, str | None]]]:
    """Add every (asset, size) mesh to `spec`; returns key -> [(mesh name, color role)]."""
    parts: dict[str, list[tuple[str, str | None]]] = {}
    for asset in catalogue.assets:
        for size, scale in catalogue.sizes.items():
            key = _key(asset, size)
            parts[key] = []
            for k, (mesh, role) in enumerate(catalogue.meshes(asset, scale)):
                name = f"{key}#{k}"
                m = spec.add_mesh(name=name)
                m.uservert = mesh.vertices.astype(np.float32).ravel().tolist()
                m.usernormal = mesh.normals.astype(np.float32).ravel().tolist()
                m.usertexcoord = mesh.uvs.astype(np.float32).ravel().tolist()
                m.userface = mesh.faces.astype(np.int32).ravel().tolist()
                m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
                parts[key].append((name, role))
    return parts


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # MuJoCo reports asset problems as ValueError with its own text
        raise GcmpError(f"could not build the {what} model: {str(exc).strip().splitlines()[0]}") from None


def _prototypes(catalogue: Catalogue) -> tuple[dict[str, _Prototype], int]:
    """Compile the library model (one static body per (asset, size)) and read its geometry."""
    spec = mujoco.MjSpec()
    parts = _add_assets(spec, catalogue)
    for key, meshes in parts.items():
        body = spec.worldbody.add_body(name=key)
        for name, _ in meshes:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, density=_DENSITY, contype=0, conaffinity=0)
    model = _compile(spec, "asset library")
    protos = {}
    for key, meshes in parts.items():
        b = model.body(key).id
        g = np.arange(model.body_geomadr[b], model.body_geomadr[b] + model.body_geomnum[b])
        asset, size = key.rsplit("@", 1)
        protos[key] = _Prototype(
            mesh_ids=model.geom_dataid[g].copy(),
            colors=tuple(role for _, role in meshes),
            geom_pos=model.geom_pos[g].copy(),
            geom_quat=model.geom_quat[g].copy(),
            geom_size=model.geom_size[g].copy(),
            geom_rbound=model.geom_rbound[g].copy(),
            geom_aabb=model.geom_aabb[g].copy(),
            mass=float(model.body_mass[b]),
            inertia=model.body_inertia[b].copy(),
            ipos=model.body_ipos[b].copy(),
            iquat=model.body_iquat[b].copy(),
            height=catalogue.assets[asset].height * catalogue.sizes[size],
        )
    return protos, max(len(m) for m in parts.values())


class SceneRenderer:
    """Renders `SceneSpec`s offscreen; one per worker process, reused across scenes.

    Use as a context manager or call `close()`; the GL context is not freed otherwise.
    """

    def __init__(self, render_cfg: RenderConfig, catalogue: Catalogue):
        render_cfg.validate()
        self.cfg = render_cfg
        self.catalogue = catalogue
        self._protos, self._parts = _prototypes(catalogue)
        self._gl = mujoco.GLContext(render_cfg.width, render_cfg.height)
        self._gl.make_current()
        self._con = None
        self._build(render_cfg.slots)

    def _build(self, slots: int) -> None:
        """Compile the render model with `slots` object slots and (re)create the render context."""
        cfg, cat = self.cfg, self.catalogue
        spec = mujoco.MjSpec()
        spec.option.timestep = _TIMESTEP
        spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_MIDPHASE  # slot geoms change; no static BVH
        spec.stat.extent = 1.0
        spec.stat.center = [0.0, 0.0, 0.0]
        vis = spec.visual
        vis.global_.offwidth, vis.global_.offheight = cfg.width, cfg.height
        vis.quality.shadowsize = cfg.shadow_size
        vis.quality.offsamples = cfg.msaa_samples
        vis.map.znear, vis.map.zfar = 0.01, 10.0
        parts = _add_assets(spec, cat)
        self._materials = {}
        for tex in cat.textures:
            mat = spec.add_material(name=f"obj_{tex}", specular=0.25, shininess=0.3)
            if tex != PLAIN:
                t = spec.add_texture(name=f"tex_{tex}", type=mujoco.mjtTexture.mjTEXTURE_2D, width=256, height=256, nchannel=3)
                t.data = object_texture(tex, 256).tobytes()
                mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = t.name
            self._materials[tex] = mat.name
        for name, tt in cat.table_textures.items():
            t = spec.add_texture(name=f"table_{name}", type=mujoco.mjtTexture.mjTEXTURE_2D, width=512, height=512, nchannel=3)
            t.data = tinted_texture(tt["pattern"], tt["dark"], tt["light"], 512).tobytes()
            mat = spec.add_material(name=f"table_{name}", specular=0.1, shininess=0.1, texuniform=True, texrepeat=[3, 3])
            mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = t.name
        spec.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.05], material=f"table_{next(iter(cat.table_textures))}")
        spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_SPOT, pos=[0, 0, 1.5], dir=[0, 0, -1], castshadow=True, cutoff=45.0, exponent=1.0)
        spec.worldbody.add_camera(name="view", pos=[0, -1, 1], fovy=45.0)
        first_mesh = next(iter(parts.values()))[0][0]
        for s in range(slots):
            body = spec.worldbody.add_body(name=f"slot{s}", pos=[0, 0, -1.0 - s])
            body.add_freejoint()
            for j in range(self._parts):
                body.add_geom(name=f"slot{s}_{j}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=first_mesh, density=_DENSITY)
        model = _compile(spec, "scene")
        self._model, self._data = model, mujoco.MjData(model)
        self._slots = slots
        self._slot_body = np.array([model.body(f"slot{s}").id for s in range(slots)])
        self._slot_geoms = np.array([[model.geom(f"slot{s}_{j}").id for j in range(self._parts)] for s in range(slots)])
        self._slot_qpos = np.array([model.jnt_qposadr[model.body_jntadr[b]] for b in self._slot_body])
        self._table_geom = model.geom("table").id
        self._mat_ids = {tex: model.material(name).id for tex, name in self._materials.items()}
        self._table_mats = {name: model.material(f"table_{name}").id for name in cat.table_textures}
        # The library model added meshes in the same order, so its mesh ids are valid here; checked once.
        for key, meshes in parts.items():
            ids = [model.mesh(name).id for name, _ in meshes]
            if ids != list(self._protos[key].mesh_ids):
                raise RuntimeError("render and library models disagree on mesh ids")
        self._rgba = {name: np.array([*rgb, 1.0]) for name, rgb in cat.colors.items()}
        self._scene = mujoco.MjvScene(model, maxgeom=slots * self._parts + 16)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[_HIDDEN_GROUP] = 0
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = model.camera("view").id
        self._rect = mujoco.MjrRect(0, 0, cfg.width, cfg.height)
        self._gl.make_current()
        if self._con is not None:
            self._con.free()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._rgb = np.empty((cfg.height, cfg.width, 3), np.uint8)
        self._depth = np.empty((cfg.height, cfg.width), np.float32)
        self._seg = np.empty((cfg.height, cfg.width, 3), np.uint8)
        self._geom_object = np.full(model.ngeom, -1, np.int32)

    # -- scene setup -------------------------------------------------------------

    def _set_objects(self, spec: SceneSpec) -> list[_Prototype]:
        m, d = self._model, self._data
        self._geom_object[:] = -1
        used, poses = [], []
        for s in range(self._slots):
            geoms = self._slot_geoms[s]
            body = self._slot_body[s]
            if s >= len(spec.objects):
                m.geom_contype[geoms] = 0
                m.geom_conaffinity[geoms] = 0
                m.geom_group[geoms] = _HIDDEN_GROUP
                continue
            obj = spec.objects[s]
            proto = self._protos[_key(obj.asset, obj.size)]
            used.append(proto)
            n = len(proto.mesh_ids)
            on, off = geoms[:n], geoms[n:]
            m.geom_dataid[on] = proto.mesh_ids
            m.geom_pos[on] = proto.geom_pos
            m.geom_quat[on] = proto.geom_quat
            m.geom_size[on] = proto.geom_size
            m.geom_rbound[on] = proto.geom_rbound
            m.geom_aabb[on] = proto.geom_aabb
            m.geom_contype[on] = 1
            m.geom_conaffinity[on] = 1
            m.geom_group[on] = 0
            for g, role in zip(on, proto.colors):
                m.geom_rgba[g] = self._rgba[role or obj.color]
                m.geom_matid[g] = self._mat_ids[obj.texture if role is None else PLAIN]
            m.geom_contype[off] = 0
            m.geom_conaffinity[off] = 0
            m.geom_group[off] = _HIDDEN_GROUP
            self._geom_object[on] = s
            m.body_mass[body] = proto.mass
            m.body_inertia[body] = proto.inertia
            m.body_ipos[body] = proto.ipos
            m.body_iquat[body] = proto.iquat
            poses.append((obj.x, obj.y, spec.drop_height, math.cos(obj.yaw / 2), 0.0, 0.0, math.sin(obj.yaw / 2)))
        # Masses changed: refresh the constants derived from them (solver scaling, subtree
        # masses). mj_setConst works at qpos0, so the scene's poses are set after it.
        mujoco.mj_setConst(m, d)
        mujoco.mj_resetData(m, d)
        for s, pose in enumerate(poses):
            d.qpos[self._slot_qpos[s]:self._slot_qpos[s] + 7] = pose
        return used

    def _set_view(self, spec: SceneSpec) -> Camera:
        m, cfg = self._model, self.cfg
        m.geom_matid[self._table_geom] = self._table_mats[spec.table_texture]
        m.geom_size[self._table_geom][:2] = (spec.table_size[0] / 2, spec.table_size[1] / 2)
        pos = np.asarray(spec.light.position)
        m.light_pos[0] = pos
        m.light_dir[0] = -pos / np.linalg.norm(pos)
        m.light_diffuse[0] = spec.light.diffuse
        m.light_specular[0] = 0.2
        m.light_ambient[0] = 0.0
        m.vis.headlight.ambient[:] = spec.light.ambient
        m.vis.headlight.diffuse[:] = 0.15
        m.vis.headlight.specular[:] = 0.0
        camera = camlib.make_camera(cfg.width, cfg.height, spec.camera.fovy, spec.camera.eye, spec.camera.target)
        m.cam_pos[0] = camera.position
        m.cam_quat[0] = camlib.mujoco_quat(camlib.world_to_camera(camera))
        m.cam_fovy[0] = spec.camera.fovy
        return camera

    # -- rendering ---------------------------------------------------------------

    def render(self, spec: SceneSpec) -> RenderedScene:
        """Build, settle and render `spec`; labels come from a segmentation render."""
        unknown = [o.asset for o in spec.objects if o.asset not in self.catalogue.assets]
        if unknown:
            raise GcmpError(f"scene uses asset '{unknown[0]}' that is not in the renderer's catalogue")
        if spec.table_texture not in self.catalogue.table_textures:
            raise GcmpError(f"scene uses table texture '{spec.table_texture}' that is not in the renderer's catalogue")
        if len(spec.objects) > self._slots:
            self._build(len(spec.objects))
        m, d = self._model, self._data
        protos = self._set_objects(spec)
        camera = self._set_view(spec)
        for _ in range(spec.settle_steps):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        image, depth, ids = self._draw()
        return self._label(spec, protos, camera, image, depth, ids)

    def _draw(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self._gl.make_current()
        return draw_frame(self._model, self._data, self._option, self._cam, self._scene, self._con, self._rect,
                          (self._rgb, self._depth, self._seg), self._geom_object)

    def _label(self, spec, protos, camera, image, depth, ids) -> RenderedScene:
        d, cat = self._data, self.catalogue
        objects, masks = [], []
        for i, (obj, proto) in enumerate(zip(spec.objects, protos)):
            mask = ids == i
            bbox, point, count = mask_labels(mask)
            body = self._slot_body[i]
            rot = d.xmat[body].reshape(3, 3)
            centre = d.xpos[body] + rot @ np.array([0.0, 0.0, proto.height / 2])
            asset = cat.assets[obj.asset]
            objects.append(
                SceneObject(
                    id=i,
                    name=asset.name,
                    shape=asset.shape,
                    color=obj.color,
                    texture=obj.texture,
                    size=obj.size,
                    category=asset.category,
                    facts=asset.facts,
                    position=tuple(float(v) for v in centre),
                    yaw=float(math.atan2(rot[1, 0], rot[0, 0])),
                    cam_position=tuple(float(v) for v in camlib.to_camera_frame(camera, centre[None])[0]),
                    bbox=bbox,
                    point=point,
                    visible_pixels=count,
                    referable=count >= self.cfg.min_visible_pixels,
                )
            )
            if self.cfg.store_masks:
                masks.append(mask)
        meta = {
            "table_texture": spec.table_texture,
            "light": {
                "azimuth": spec.light.azimuth,
                "elevation": spec.light.elevation,
                "diffuse": spec.light.diffuse,
                "ambient": spec.light.ambient,
                "position": list(spec.light.position),
            },
            "camera": {
                "distance": spec.camera.distance,
                "elevation": spec.camera.elevation,
                "azimuth": spec.camera.azimuth,
                "target": list(spec.camera.target),
                "fovy": spec.camera.fovy,
            },
        }
        graph = SceneGraph(objects=tuple(objects), camera=camera, meta=meta)
        return RenderedScene(image=image, depth=depth, masks=masks, graph=graph, meta=meta)

    def close(self) -> None:
        """Free the render context and the GL context (idempotent)."""
        free_contexts(self._gl, self._con)
        self._gl = self._con = None

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
