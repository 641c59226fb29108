"""A MuJoCo tabletop with a suction gripper: the world that ramp_lite programs act in.

Scenes use the data engine's assets (catalogue meshes, colors, textures) and its
camera, light and table sampling. Each `reset` compiles one small model holding
only that scene's objects; the render context is made once per model.

- Objects are free bodies. Everyday objects and shapes collide through their mesh
  (MuJoCo takes the convex hull); containers (`EnvConfig.containers`) keep their
  mesh for the image only and collide through a floor and a ring of wall boxes, so
  that objects really fall into them.
- Fixtures (`EnvConfig.fixtures`, e.g. the three-sided rectangle objects are swept into) are
  static bodies that collide through each of their parts; markings (`EnvConfig.markings`, the
  boundary line) are static, seen and never felt (a task checks whether an object touched one).
- The gripper is a mocap body with one weld constraint per object, all off.
  Suction: the gripper goes down at the pick point onto the first surface a
  vertical ray hits there, the weld to that object is switched on (`eq_active`)
  with the current relative pose, the object is carried along waypoints (lift,
  move, turn, lower), the weld is switched off and the scene settles.
- The spatula is a second mocap body, a flat blade that collides with objects: `push` lowers it
  at a start point and drags it in a straight line to an end point, so objects are shoved along
  the table by contact forces; `sweep` pushes one object to a goal, around an area to avoid.
- While anything moves, object positions are sampled into `trace` (a task checks constraints
  on the whole motion, e.g. that no swept object ever touched the line).
- Pixel targets become world points through the depth image and the camera
  (`gcmp.data_gen.camera.pixel_to_world`).
- Images are drawn by the data engine's `SceneRenderer` (`show`: the objects at the
  physics model's current poses), so the environment's images are made exactly like a
  dataset's; the physics model itself is never rendered. They are drawn only when asked
  for (`observe`), and cached until the next action changes the scene.

The GL backend is chosen by `gcmp.data_gen.render`, imported before mujoco.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

# render sets MUJOCO_GL before mujoco is imported
from gcmp.data_gen.render import RenderConfig, SceneRenderer

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from gcmp.config import config_error  # noqa: E402
from gcmp.data_gen import camera as camlib  # noqa: E402
from gcmp.data_gen.catalogue import Catalogue  # noqa: E402
from gcmp.data_gen.scene import AssetPool, ObjectSpec, SceneConfig, SceneSpec, sample_scene  # noqa: E402
from gcmp.data_gen.scene_graph import Camera, SceneGraph  # noqa: E402
from gcmp.errors import GcmpError  # noqa: E402
from ramp_lite.api import Box, Point  # noqa: E402

_HIDDEN_GROUP = 3  # collision-only geoms (container walls)
_DENSITY = 600.0  # kg/m^3 for objects
_CONTAINER_DENSITY = 3000.0  # containers are heavy so that a dropped object does not push them
_WALLS = 16  # wall boxes of a container
_MARKING_GROUP = 4  # markings: the suction ray passes through them
_GRIPPER_GROUP = 5  # the gripper's and the spatula's geoms: not met by the suction ray
_RAY_GROUPS = np.array([1, 1, 1, 1, 0, 0], np.uint8)
_TRACE_EVERY = 10  # steps between samples of the motion trace


@dataclass
class EnvConfig:
    """The tabletop environment.

    Args:
        render: image size and quality (the data engine's render settings).
        scene: camera, light and table ranges (the data engine's scene settings; its
            object fields are not used, tasks place the objects).
        containers: assets that objects are put into (they get a floor and walls).
        fixtures: assets that stay where they are put and collide through each of their parts
            (hollow shapes such as the three-sided rectangle of the sweeping tasks).
        markings: assets that stay where they are put and collide with nothing (lines on the table).
        timestep: physics timestep (s); coarse on purpose, the scenes are simple.
        lift_height: height of a carried object's bottom above the table (m).
        speed: gripper speed while carrying (m/s).
        turn_speed: gripper turn rate while carrying (degrees/s).
        release_gap: a placed object is let go this far above the surface below it (m).
        settle_steps: most steps to wait for the scene to come to rest after an action.
        settle_speed: the scene is at rest when no body moves faster (m/s).
        workspace: half extents (x, y) of the table region objects must stay in (m).
        push_speed: spatula speed while pushing (m/s).
        spatula: half extents of the spatula blade (m): along the blade, thickness, height.
    """

    render: RenderConfig = field(default_factory=lambda: RenderConfig(shadow_size=1024, store_masks=False))
    scene: SceneConfig = field(default_factory=SceneConfig)
    containers: list[str] = field(default_factory=lambda: ["bowl", "plate"])
    fixtures: list[str] = field(default_factory=list)
    markings: list[str] = field(default_factory=list)
    timestep: float = 0.004
    lift_height: float = 0.12
    speed: float = 0.8
    turn_speed: float = 360.0
    release_gap: float = 0.006
    settle_steps: int = 250
    settle_speed: float = 0.01
    workspace: tuple[float, float] = (0.32, 0.26)
    push_speed: float = 0.25
    spatula: tuple[float, float, float] = (0.03, 0.004, 0.02)

    def validate(self) -> None:
        self.render.validate()
        self.scene.validate()
        for key in ("timestep", "lift_height", "speed", "turn_speed", "push_speed"):
            if getattr(self, key) <= 0:
                raise config_error(f"env.{key}", "must be positive")
        if self.release_gap < 0 or self.settle_steps < 1:
            raise config_error("env.settle_steps", "release_gap must be >= 0 and settle_steps >= 1")
        if min(self.workspace) <= 0:
            raise config_error("env.workspace", "half extents must be positive")
        if min(self.spatula) <= 0:
            raise config_error("env.spatula", "half extents must be positive")
        groups = {"containers": self.containers, "fixtures": self.fixtures, "markings": self.markings}
        for key, names in groups.items():
            for other, others in groups.items():
                both = sorted(set(names) & set(others))
                if other > key and both:
                    raise config_error(f"env.{other}", f"'{both[0]}' is also one of env.{key}")


@dataclass(frozen=True)
class EnvScene:
    """What `reset` builds: the objects (poses on the table) with the view, and start heights.

    `heights[i]` is how far above the table object i's bottom starts (0 on the table;
    larger when it starts on another object or in a container).
    """

    spec: SceneSpec
    heights: tuple[float, ...]


@dataclass
class Observation:
    """What the camera sees now."""

    image: np.ndarray  # (H, W, 3) uint8
    depth: np.ndarray  # (H, W) float32, metres along the optical axis
    camera: Camera
    graph: SceneGraph  # ground truth with boxes from segmentation (perceptors choose what to use)


@dataclass(frozen=True)
class ActionEvent:
    """One primitive the robot ran: which object it held or swept (None: nothing) and where it ended."""

    kind: str  # "pick_place", "rotate", "push" or "sweep"
    object_id: int | None
    container_id: int | None  # container the object ended in, None if none
    moved: bool
    position: tuple[float, float] | None = None  # where the object ended (world x, y)


RAISED_Z = 0.003  # a surface this far (m) above the table top is an object's, not the table's


def raised_pixels(depth: np.ndarray, camera: Camera, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Whether each pixel (`xs`, `ys`: integer arrays of one shape) shows a surface more than
    `RAISED_Z` above the table in `depth` seen by `camera`."""
    world = camlib.unproject(camera, np.stack([xs.ravel(), ys.ravel()], axis=1).astype(float), depth[ys, xs].ravel())
    return (world[:, 2] > RAISED_Z).reshape(xs.shape)


_INSET = np.zeros((5, 5), bool)
_INSET[2, :] = _INSET[:, 2] = True  # 2 px along both axes


def inner_pixels(mask: np.ndarray, border_inside: bool = False) -> np.ndarray:
    """The pixels of `mask` with 2 px of `mask` on each side along both axes (where a suction meets a
    body's top, not its edge); `border_inside`: whether what lies beyond the array counts as mask."""
    from scipy import ndimage

    return ndimage.binary_erosion(mask, structure=_INSET, border_value=int(border_inside))


def surface_point(depth: np.ndarray, camera: Camera, box: Box, towards: Point) -> Point | None:
    """The pixel of `box` nearest `towards` where `depth` (seen by `camera`) shows a surface raised
    above the table, at least 2 px in from the raised area's edges and the box's (`inner_pixels`;
    any raised pixel where none is that far in); None when the box shows only table."""
    h, w = depth.shape
    x1, y1 = max(int(box.x1), 0), max(int(box.y1), 0)
    x2, y2 = min(int(math.ceil(box.x2)), w - 1), min(int(math.ceil(box.y2)), h - 1)
    if x2 < x1 or y2 < y1:
        return None
    ys, xs = np.mgrid[y1:y2 + 1, x1:x2 + 1]
    raised = raised_pixels(depth, camera, xs, ys)
    inner = inner_pixels(raised)
    mask = inner if inner.any() else raised
    if not mask.any():
        return None
    d = np.where(mask, (xs - towards.x) ** 2 + (ys - towards.y) ** 2, np.inf)
    k = np.unravel_index(int(np.argmin(d)), d.shape)
    return Point(float(xs[k]), float(ys[k]))


def sample_view(cfg: EnvConfig, catalogue: Catalogue, objects: list[ObjectSpec], rng: np.random.Generator) -> SceneSpec:
    """A `SceneSpec` with `objects` and a camera, light and table drawn from `cfg.scene`."""
    # the data engine's sampler draws the view together with objects: draw one, keep the view
    one = replace(cfg.scene, min_objects=1, max_objects=1)
    spec = sample_scene(one, catalogue, AssetPool(assets=[sorted(catalogue.assets)[0]]), rng)
    return replace(spec, objects=tuple(objects))


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, a, b)
    return out


def _quat_inv(q: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_negQuat(out, q)
    return out


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    mujoco.mju_rotVecQuat(out, v, q)
    return out


def _yaw_of(q: np.ndarray) -> float:
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


class TabletopEnv:
    """The environment; see the module docstring. Call `close()` (or use `with`) to free GL."""

    def __init__(self, cfg: EnvConfig | None = None, catalogue: Catalogue | None = None):
        self.cfg = cfg or EnvConfig()
        self.cfg.validate()
        self.catalogue = catalogue or Catalogue.load()
        for key in ("containers", "fixtures", "markings"):
            for i, name in enumerate(getattr(self.cfg, key)):
                if name not in self.catalogue.assets:
                    raise config_error(f"env.{key}[{i}]", f"unknown asset '{name}'")
        self._renderer = SceneRenderer(self.cfg.render, self.catalogue)
        self._meshes: dict[tuple[str, str], tuple] = {}
        self.model = self.data = None
        self.scene: EnvScene | None = None
        self.steps = 0
        self.events: list[ActionEvent] = []
        self.trace: list[np.ndarray] = []

    # -- building ----------------------------------------------------------------

    def reset(self, scene: EnvScene) -> None:
        """Build `scene`, let it settle, and clear the step counter and the event log."""
        spec = scene.spec
        if len(scene.heights) != len(spec.objects):
            raise GcmpError(f"scene has {len(spec.objects)} objects but {len(scene.heights)} start heights")
        unknown = [o.asset for o in spec.objects if o.asset not in self.catalogue.assets]
        if unknown:
            raise GcmpError(f"scene uses asset '{unknown[0]}' that is not in the catalogue")
        self.scene = scene
        self.model = self._compile(scene)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._bodies = np.array([m.body(f"obj{i}").id for i in range(len(spec.objects))])
        self._welds = np.array([m.equality(f"suction{i}").id for i in range(len(spec.objects))])
        self._gripper = m.body("gripper").id
        self._mocap = int(m.body_mocapid[self._gripper])
        self._spatula = int(m.body_mocapid[m.body("spatula").id])
        self._geom_object = np.full(m.ngeom, -1, np.int32)
        for i, b in enumerate(self._bodies):
            self._geom_object[m.geom_bodyid == b] = i
        self._heights = np.array([self.catalogue.assets[o.asset].height * self.catalogue.sizes[o.size] for o in spec.objects])
        self._radii = np.array([self.catalogue.size_of(o.asset, o.size) for o in spec.objects])
        self._is_container = np.array([o.asset in self.cfg.containers for o in spec.objects])
        self._is_static = np.array([o.asset in self.cfg.fixtures or o.asset in self.cfg.markings for o in spec.objects])
        self._camera = camlib.make_camera(self.cfg.render.width, self.cfg.render.height, spec.camera.fovy,
                                          spec.camera.eye, spec.camera.target)
        self._park()
        mujoco.mj_forward(m, self.data)
        self._settle()
        self.steps = 0
        self.events = []
        self.trace = []
        self._obs: Observation | None = None
        self._start = self.poses()

    def _compile(self, scene: EnvScene) -> mujoco.MjModel:
        cfg, cat, spec = self.cfg, self.catalogue, scene.spec
        s = mujoco.MjSpec()
        s.option.timestep = cfg.timestep
        s.stat.extent = 1.0
        s.stat.center = [0.0, 0.0, 0.0]
        # physics only: the renderer draws the scene (`observe`), so no materials, light or camera
        s.worldbody.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_PLANE,
                             size=[spec.table_size[0] / 2, spec.table_size[1] / 2, 0.05])
        gripper = s.worldbody.add_body(name="gripper", mocap=True, pos=[0, 0, 1.0])
        gripper.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.008, 0.01, 0], contype=0, conaffinity=0,
                         group=_GRIPPER_GROUP, rgba=[0.2, 0.2, 0.2, 1])
        spatula = s.worldbody.add_body(name="spatula", mocap=True, pos=[0, 0, 1.0])
        spatula.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=list(cfg.spatula), group=_GRIPPER_GROUP,
                         friction=[0.3, 0.005, 0.0001], rgba=[0.3, 0.3, 0.3, 1])

        meshes_added: set[str] = set()
        for i, (obj, height) in enumerate(zip(spec.objects, scene.heights)):
            scale = cat.sizes[obj.size]
            container = obj.asset in cfg.containers
            fixture, marking = obj.asset in cfg.fixtures, obj.asset in cfg.markings
            body = s.worldbody.add_body(name=f"obj{i}", pos=[obj.x, obj.y, height + 0.001], quat=_yaw_quat(obj.yaw).tolist())
            if not (fixture or marking):
                body.add_freejoint()
            for k, (vertices, faces) in enumerate(self._mesh_lists(obj.asset, obj.size)):
                name = f"{obj.asset}@{obj.size}#{k}"
                if name not in meshes_added:
                    m = s.add_mesh(name=name)
                    m.uservert = vertices
                    m.userface = faces
                    meshes_added.add(name)
                solid = not (container or fixture or marking)
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name,
                              density=_DENSITY if solid else 0.0, contype=int(solid), conaffinity=int(solid),
                              group=_MARKING_GROUP if marking else 0)
            if fixture:
                self._add_part_collision(s, body, obj.asset, scale, meshes_added)
            if container:
                self._add_walls(body, cat.assets[obj.asset].footprint * scale, cat.assets[obj.asset].height * scale)
            s.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY, name=f"suction{i}",
                           name1="gripper", name2=f"obj{i}", active=False, solref=[0.01, 1.0])
        try:
            model = s.compile()
        except Exception as exc:  # MuJoCo reports model problems as ValueError with its own text
            raise GcmpError(f"could not build the environment model: {str(exc).strip().splitlines()[0]}") from None
        return model

    def _mesh_lists(self, asset: str, size: str) -> tuple[tuple[list[float], list[int]], ...]:
        """(vertices, faces) of each mesh part of (asset, size) as the flat lists MjSpec takes (cached)."""
        key = (asset, size)
        if key not in self._meshes:
            cat = self.catalogue
            self._meshes[key] = tuple(
                (mesh.vertices.astype(np.float32).ravel().tolist(), mesh.faces.astype(np.int32).ravel().tolist())
                for mesh, _ in cat.meshes(asset, cat.sizes[size]))
        return self._meshes[key]
    def _add_part_collision(self, s: mujoco.MjSpec, body, asset: str, scale: float, added: set[str]) -> None:
        """One collision-only mesh geom per part: the convex hull of each part, not of the whole."""
        for k, mesh in enumerate(self.catalogue.part_meshes(asset, scale)):
            name = f"{asset}@{scale:g}.part{k}"
            if name not in added:
                m = s.add_mesh(name=name)
                m.uservert = mesh.vertices.astype(np.float32).ravel().tolist()
                m.userface = mesh.faces.astype(np.int32).ravel().tolist()
                added.add(name)
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name, group=_HIDDEN_GROUP, rgba=[0, 0, 0, 0])

    @staticmethod
    def _add_walls(body, radius: float, height: float) -> None:
        """Floor disc and a ring of slanted wall boxes inside a container's outline (collision only)."""
        floor_r, thick = 0.6 * radius, max(0.002, 0.12 * height)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[floor_r, thick / 2, 0], pos=[0, 0, thick / 2],
                      group=_HIDDEN_GROUP, density=_CONTAINER_DENSITY, rgba=[0, 0, 0, 0])
        slant = math.atan2(radius - floor_r, height)
        length = math.hypot(radius - floor_r, height)
        mid = (floor_r + radius) / 2
        half_w = math.pi * radius / _WALLS * 1.1
        for k in range(_WALLS):
            a = 2 * math.pi * k / _WALLS
            # wall k: tangent along y' (after yaw a), leaning outward by `slant` about its tangent
            quat = _quat_mul(_yaw_quat(a), np.array([math.cos(slant / 2), 0.0, math.sin(slant / 2), 0.0]))
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.002, half_w, length / 2],
                          pos=[mid * math.cos(a), mid * math.sin(a), height / 2], quat=quat.tolist(),
                          group=_HIDDEN_GROUP, density=_CONTAINER_DENSITY, rgba=[0, 0, 0, 0])

    # -- state -------------------------------------------------------------------

    @property
    def num_objects(self) -> int:
        return len(self._bodies)

    @property
    def camera(self) -> Camera:
        """The camera of this scene."""
        return self._camera

    def is_container(self, i: int) -> bool:
        """Whether object i is one of the containers."""
        return bool(self._is_container[i])

    def is_static(self, i: int) -> bool:
        """Whether object i is a fixture or a marking (it never moves)."""
        return bool(self._is_static[i])

    def poses(self) -> list[tuple[np.ndarray, float]]:
        """(position of the body origin = bottom centre, yaw in radians) of every object."""
        d = self.data
        return [(d.xpos[b].copy(), _yaw_of(d.xquat[b])) for b in self._bodies]

    def start_poses(self) -> list[tuple[np.ndarray, float]]:
        """`poses()` right after `reset`."""
        return self._start

    def centre(self, i: int) -> np.ndarray:
        """World centre of object i (half its height above its bottom)."""
        b = self._bodies[i]
        return self.data.xpos[b] + self.data.xmat[b].reshape(3, 3) @ np.array([0.0, 0.0, self._heights[i] / 2])

    def container_of(self, i: int, tolerance: float = 0.0, only: int | None = None) -> int | None:
        """The container object i lies in: its centre above the container's bottom and within its
        outline (+ `tolerance` m); the nearest one, or None. `only`: consider that container alone."""
        c = self.centre(i)
        candidates = [only] if only is not None else np.flatnonzero(self._is_container)
        best = None
        for k in candidates:
            if k == i:
                continue
            pos = self.data.xpos[self._bodies[k]]
            dist = math.hypot(c[0] - pos[0], c[1] - pos[1])
            if dist <= self._radii[k] + tolerance and c[2] > pos[2] and (best is None or dist < best[0]):
                best = (dist, int(k))
        return None if best is None else best[1]

    def in_workspace(self, i: int) -> bool:
        """Whether object i is still on the table within the workspace."""
        p = self.data.xpos[self._bodies[i]]
        hx, hy = self.cfg.workspace
        return abs(p[0]) <= hx and abs(p[1]) <= hy and p[2] > -0.02

    def radius(self, i: int) -> float:
        """Footprint radius of object i (m)."""
        return float(self._radii[i])

    def height(self, i: int) -> float:
        """Height of object i (m)."""
        return float(self._heights[i])

    # -- observing ---------------------------------------------------------------

    def observe(self) -> Observation:
        """RGB, depth, camera and the labelled scene graph of the current state (cached)."""
        if self._obs is None:
            d = self.data
            shown = self._renderer.show(self.scene.spec, [(d.xpos[b], d.xquat[b]) for b in self._bodies])
            self._obs = Observation(shown.image, shown.depth, self._camera, shown.graph)
        return self._obs

    def get_image(self) -> np.ndarray:
        """The current RGB image."""
        return self.observe().image

    # -- pixels to world -----------------------------------------------------------

    def pixel_to_world(self, target: Box | Point) -> np.ndarray:
        """The world point seen at a pixel point (a box: its centre), through depth and the camera."""
        p = target.center if isinstance(target, Box) else target
        if not (isinstance(p, Point) and math.isfinite(p.x) and math.isfinite(p.y)):
            raise GcmpError(f"not a pixel target: {target!r}")
        return camlib.pixel_to_world(self._camera, self.observe().depth, (p.x, p.y))

    def free_xy(self, rng: np.random.Generator | None = None) -> np.ndarray:
        """A world (x, y) on the table within the workspace, at least 4 cm from every object's outline
        (the freest of 200 draws when no such spot exists)."""
        rng = rng or np.random.default_rng(self.steps)
        hx, hy = self.cfg.workspace
        poses = self.poses()
        best, best_gap = None, -1.0
        for _ in range(200):
            xy = rng.uniform([-0.8 * hx, -0.8 * hy], [0.8 * hx, 0.8 * hy])
            gap = min(math.hypot(*(xy - p[:2])) - r for (p, _), r in zip(poses, self._radii))
            if gap > best_gap:
                best, best_gap = xy, gap
            if gap > 0.04:
                break
        return best

    def free_spot(self) -> Point:
        """`free_xy` as a pixel point."""
        xy = self.free_xy()
        uv, _ = camlib.project(self._camera, np.array([[xy[0], xy[1], 0.0]]))
        return Point(float(uv[0, 0]), float(uv[0, 1]))

    # -- actions -------------------------------------------------------------------

    def grasp_point(self, target: Box | Point) -> Point:
        """Where to put the suction cup for a pixel target: a point as it is; for a box, the pixel
        nearest its centre where the depth image shows a surface raised above the table (2 px in
        from its edges; `surface_point`), so that hollow or bent shapes (a ring, an L, a V) are met
        on their body."""
        if isinstance(target, Point):
            return target
        found = surface_point(self.observe().depth, self._camera, target, target.center)
        return target.center if found is None else found

    def pick_place(self, pick: Box | Point, place: Box | Point, yaw: float | None = None) -> bool:
        """Pick what lies at pixel `pick` (a box: see `grasp_point`) and put it at pixel `place`
        (absolute `yaw` in degrees if given)."""
        return self.pick_place_world(self._suction_xy(pick), self.pixel_to_world(place)[:2],
                                     None if yaw is None else math.radians(yaw))

    def rotate(self, obj: Box | Point, degrees: float) -> bool:
        """Turn what lies at pixel `obj` in place by `degrees` (counter-clockwise seen from above)."""
        return self.rotate_world(self._suction_xy(obj), math.radians(float(degrees)))

    def pick_place_world(self, pick_xy, place_xy, yaw: float | None = None) -> bool:
        """World-frame pick and place (what the oracle policies call): True when something was carried."""
        held = self._grasp(pick_xy)
        if held is None:
            self.events.append(ActionEvent("pick_place", None, None, False))
            return False
        turn = 0.0 if yaw is None else _wrap(yaw - _yaw_of(self.data.xquat[self._bodies[held]]))
        self._carry(held, np.asarray(place_xy, float), turn)
        self.events.append(ActionEvent("pick_place", held, self.container_of(held), True, self._xy(held)))
        return True

    def rotate_world(self, xy, angle: float) -> bool:
        """World-frame rotation in place of what lies at `xy` by `angle` radians."""
        held = self._grasp(xy)
        if held is None:
            self.events.append(ActionEvent("rotate", None, None, False))
            return False
        centre = self.data.xpos[self._bodies[held]][:2].copy()
        self._carry(held, centre, _wrap(float(angle)), lift=0.03)  # a turn by 370 degrees ends as one by 10
        self.events.append(ActionEvent("rotate", held, self.container_of(held), True, self._xy(held)))
        return True

    def _xy(self, i: int) -> tuple[float, float]:
        p = self.data.xpos[self._bodies[i]]
        return float(p[0]), float(p[1])

    def push(self, start: Box | Point, end: Box | Point) -> bool:
        """Drag the spatula along the table from pixel `start` to pixel `end`; True when something moved."""
        return self.push_world(self.pixel_to_world(start)[:2], self.pixel_to_world(end)[:2])

    def sweep(self, obj: Box | Point, place: Box | Point, avoid: Box | None = None) -> bool:
        """Push the object at pixel `obj` with the spatula so that it ends at pixel `place`, around the
        table area under box `avoid` if given; True when the object moved."""
        rect = None if avoid is None else self.box_rect(avoid)
        return self.sweep_world(self._suction_xy(obj), self.pixel_to_world(place)[:2], rect)

    def _suction_xy(self, target: Box | Point) -> np.ndarray:
        """The table (x, y) above which to go down for a pixel target (see `grasp_point`). A pixel on
        an object's side face lies in front of its body: step away from the camera until the way
        down meets the object (at most 2 cm)."""
        seen = self.pixel_to_world(self.grasp_point(target))
        xy = seen[:2]
        if seen[2] < RAISED_Z or self.surface(xy)[1] is not None:
            return xy
        away = xy - self._camera.position[:2]
        away = away / max(float(np.linalg.norm(away)), 1e-9)
        for step in np.arange(0.002, 0.021, 0.002):
            if self.surface(xy + step * away)[1] is not None:
                return xy + step * away
        return xy

    def box_rect(self, box: Box) -> tuple[float, float, float, float]:
        """The world rectangle (centre x, y, half extents x, y) of the table seen inside a pixel box."""
        corners = [Point(x, y) for x in (box.x1, box.x2) for y in (box.y1, box.y2)]
        xy = np.array([camlib.pixel_to_world(self._camera, self.observe().depth, (p.x, p.y))[:2] for p in corners])
        lo, hi = xy.min(axis=0), xy.max(axis=0)
        return float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), float((hi[0] - lo[0]) / 2), float((hi[1] - lo[1]) / 2)

    def push_world(self, start_xy, end_xy) -> bool:
        """World-frame push: the spatula blade, across the direction of motion, goes down at `start_xy`,
        slides to `end_xy` and comes up again. True when any object moved more than 2 mm."""
        before = self._positions()
        self._push(np.asarray(start_xy, float), np.asarray(end_xy, float))
        moved = bool(np.any(np.linalg.norm(self._positions()[:, :2] - before[:, :2], axis=1) > 0.002))
        self.events.append(ActionEvent("push", None, None, moved))
        return moved

    def sweep_world(self, obj_xy, goal_xy, avoid: tuple[float, float, float, float] | None = None) -> bool:
        """Push the object at `obj_xy` until it lies at `goal_xy`. With `avoid` (centre x, y and half
        extents of a rectangle), the object's footprint keeps out of it: when the straight way would
        pass through, the object goes by the nearer corner first."""
        _, held = self.surface(obj_xy)
        if held is None or self.is_static(held):
            self.events.append(ActionEvent("sweep", None, None, False))
            return False
        start = self._xy(held)
        r = float(self._radii[held])
        goal = np.asarray(goal_xy, float)
        for waypoint in _detour(np.array(start), goal, avoid, r + 0.012):
            for _ in range(3):  # a push ends short when the object turns against the blade: push again
                here = np.array(self._xy(held))
                step = waypoint - here
                length = float(np.linalg.norm(step))
                if length < 0.005:
                    break
                direction = step / length
                behind = 0.7 * r + self.cfg.spatula[1]
                self._push(here - direction * (r + self.cfg.spatula[1] + 0.012), waypoint - direction * behind)
        end = self._xy(held)
        moved = math.dist(start, end) > 0.002
        self.events.append(ActionEvent("sweep", held, self.container_of(held), moved, end))
        return moved

    def _push(self, start: np.ndarray, end: np.ndarray) -> None:
        d, cfg = self.data, self.cfg
        length = float(np.linalg.norm(end - start))
        if length < 1e-4:
            return
        dx, dy = (end - start) / length
        quat = _yaw_quat(math.atan2(-dx, dy))  # the blade's local y axis along the motion
        low, high = cfg.spatula[2] + 0.001, cfg.spatula[2] + 0.07
        d.mocap_quat[self._spatula] = quat
        d.mocap_pos[self._spatula] = [start[0], start[1], high]
        for _ in range(3):
            self._step()
        path = [np.array([start[0], start[1], low]), np.array([end[0], end[1], low]), np.array([end[0], end[1], high])]
        pos = np.array([start[0], start[1], high])
        for goal, speed in zip(path, (cfg.speed, cfg.push_speed, cfg.speed)):
            n = max(3, int(math.ceil(np.linalg.norm(goal - pos) / speed / cfg.timestep)))
            for k in range(1, n + 1):
                d.mocap_pos[self._spatula] = pos + k / n * (goal - pos)
                self._step()
            pos = goal
        d.mocap_pos[self._spatula] = [0.0, 0.0, 1.0]
        self._settle()
        self._obs = None

    def _positions(self) -> np.ndarray:
        return self.data.xpos[self._bodies].copy()

    def surface(self, xy, exclude: int | None = None) -> tuple[float, int | None]:
        """Height of the first surface a vertical ray meets at `xy` (passing through object `exclude`),
        and the object it belongs to (None: the table)."""
        geom = np.array([-1], np.int32)
        start = np.array([float(xy[0]), float(xy[1]), 1.0])
        skip = -1 if exclude is None else int(self._bodies[exclude])
        dist = mujoco.mj_ray(self.model, self.data, start, np.array([0.0, 0.0, -1.0]), _RAY_GROUPS, 1, skip, geom)
        if dist < 0:
            return 0.0, None
        obj = int(self._geom_object[geom[0]]) if geom[0] >= 0 else -1
        return 1.0 - dist, (obj if obj >= 0 else None)

    def _grasp(self, xy) -> int | None:
        """Suction at `xy`: the object whose surface the gripper meets, welded on; None if only table
        (or a fixture, which does not come off the table)."""
        z, obj = self.surface(xy)
        if obj is None or self.is_static(obj):
            return None
        d, m = self.data, self.model
        d.mocap_pos[self._mocap] = [float(xy[0]), float(xy[1]), z]
        d.mocap_quat[self._mocap] = [1.0, 0.0, 0.0, 0.0]
        body = self._bodies[obj]
        # weld relpose: the pose of the object in the gripper frame, so switching on does not jerk
        q_g = d.mocap_quat[self._mocap].copy()
        rel_pos = _rotate(_quat_inv(q_g), d.xpos[body] - d.mocap_pos[self._mocap])
        rel_quat = _quat_mul(_quat_inv(q_g), d.xquat[body])
        # eq_data of a weld: anchor (3), relpose (7), torque scale
        m.eq_data[self._welds[obj], :11] = [0.0, 0.0, 0.0, *rel_pos, *rel_quat, 1.0]
        d.eq_active[self._welds[obj]] = 1
        self._obs = None
        return obj

    def _carry(self, held: int, place_xy: np.ndarray, turn: float, lift: float | None = None) -> None:
        """Move the held object: up, over to `place_xy` turning by `turn`, down, let go, settle."""
        d = self.data
        body = self._bodies[held]
        p0, q0 = d.xpos[body].copy(), d.xquat[body].copy()
        g_pos, g_quat = d.mocap_pos[self._mocap].copy(), d.mocap_quat[self._mocap].copy()
        grip_in_obj = _rotate(_quat_inv(q0), g_pos - p0)  # gripper pose in the object frame
        grip_quat_in_obj = _quat_mul(_quat_inv(q0), g_quat)
        top = self.cfg.lift_height if lift is None else p0[2] + lift
        floor, _ = self.surface(place_xy, exclude=held)
        target_z = floor + self.cfg.release_gap
        waypoints = [  # (object bottom position, yaw turned so far)
            (np.array([p0[0], p0[1], max(top, p0[2])]), 0.0),
            (np.array([place_xy[0], place_xy[1], max(top, p0[2])]), turn),
            (np.array([place_xy[0], place_xy[1], target_z]), turn),
        ]
        pos, ang = p0.copy(), 0.0
        for goal, goal_ang in waypoints:
            n = max(3, int(math.ceil(max(np.linalg.norm(goal - pos) / self.cfg.speed,
                                         abs(goal_ang - ang) / math.radians(self.cfg.turn_speed)) / self.cfg.timestep)))
            for k in range(1, n + 1):
                t = k / n
                q = _quat_mul(_yaw_quat(ang + t * (goal_ang - ang)), q0)
                d.mocap_pos[self._mocap] = pos + t * (goal - pos) + _rotate(q, grip_in_obj)
                d.mocap_quat[self._mocap] = _quat_mul(q, grip_quat_in_obj)
                self._step()
            pos, ang = goal, goal_ang
        for _ in range(10):  # let the soft weld catch up before letting go
            self._step()
        d.eq_active[self._welds[held]] = 0
        self._park()
        self._settle()
        self._obs = None

    def _park(self) -> None:
        self.data.mocap_pos[self._mocap] = [0.0, 0.0, 1.0]
        self.data.mocap_quat[self._mocap] = [1.0, 0.0, 0.0, 0.0]

    def _step(self) -> None:
        mujoco.mj_step(self.model, self.data)
        self.steps += 1
        if self.steps % _TRACE_EVERY == 0:
            self.trace.append(self._positions())

    def _settle(self) -> None:
        # free joints: 3 linear then 3 angular velocities; contacts of flat meshes keep a tiny
        # angular jitter at this timestep, so rest means slow linear motion and slow turning
        qvel = self.data.qvel.reshape(-1, 6)
        for k in range(self.cfg.settle_steps):
            self._step()
            if k >= 5 and np.abs(qvel[:, :3]).max() < self.cfg.settle_speed and np.abs(qvel[:, 3:]).max() < 0.5:
                break

    def close(self) -> None:
        """Free the renderer's GL context (idempotent)."""
        self._renderer.close()

    def __enter__(self) -> TabletopEnv:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _wrap(angle: float) -> float:
    """`angle` in (-pi, pi]."""
    return math.atan2(math.sin(angle), math.cos(angle))


def _detour(start: np.ndarray, goal: np.ndarray, avoid: tuple[float, float, float, float] | None,
            margin: float) -> list[np.ndarray]:
    """Waypoints from `start` to `goal` (goal last) whose straight segments keep `margin` away from
    the rectangle `avoid`: the goal alone, or by one or two corners of the grown rectangle, the
    shortest such way (the straight one when there is none)."""
    if avoid is None or not _crosses(start, goal, avoid, margin):
        return [goal]
    cx, cy, hx, hy = avoid
    corners = [np.array([cx + sx * (hx + 1.5 * margin), cy + sy * (hy + 1.5 * margin)]) for sx in (-1, 1) for sy in (-1, 1)]
    ways = [[c] for c in corners] + [[c, d] for c in corners for d in corners if c is not d]
    best = None
    for way in ways:
        points = [start, *way, goal]
        if any(_crosses(a, b, avoid, margin) for a, b in zip(points, points[1:])):
            continue
        length = sum(float(np.linalg.norm(b - a)) for a, b in zip(points, points[1:]))
        if best is None or length < best[0]:
            best = (length, [*way, goal])
    return [goal] if best is None else best[1]


def _crosses(a: np.ndarray, b: np.ndarray, rect: tuple[float, float, float, float], margin: float) -> bool:
    """Whether the segment a-b comes within `margin` of the rectangle (sampled every 2 mm)."""
    cx, cy, hx, hy = rect
    n = max(2, int(np.linalg.norm(b - a) / 0.002))
    pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
    gx = np.maximum(np.abs(pts[:, 0] - cx) - hx, 0.0)
    gy = np.maximum(np.abs(pts[:, 1] - cy) - hy, 0.0)
    return bool(np.any(np.hypot(gx, gy) < margin))
