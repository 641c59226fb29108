"""Procedural triangle meshes for the asset catalogue, as plain numpy arrays.

Every part of every asset becomes a `MeshData` (vertices, faces, normals, texture
coordinates) so that one code path gives MuJoCo all geometry, and 2D textures map
the same way on a block, a bowl or a user's OBJ file. Generators:

- `box`, `cylinder`, `sphere` (primitives with texture coordinates),
- `extrude` a 2D polygon (stars, hearts, letters, ...; caps by ear clipping),
- `lathe` a (radius, height) profile around z (bowls, cups, rings, bottles),
- `tube` sweeps a circle of varying radius along a path (bananas, handles),
- `load_mesh_file` reads an OBJ or STL file through MuJoCo's own parser.

Texture coordinates are in world units divided by `TEXTURE_PERIOD`, so a pattern
has the same physical scale on every base-size asset. Units are metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from gcmp.errors import GcmpError

TEXTURE_PERIOD = 0.05  # metres of surface per texture repeat


@dataclass(frozen=True)
class MeshData:
    """A triangle mesh with per-vertex normals and texture coordinates."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int32, counter-clockwise seen from outside
    normals: np.ndarray  # (V, 3) float64, unit length
    uvs: np.ndarray  # (V, 2) float64

    def transformed(self, pos: Sequence[float] = (0, 0, 0), euler_deg: Sequence[float] = (0, 0, 0)) -> MeshData:
        """The mesh rotated by extrinsic x-y-z Euler angles (degrees), then moved by `pos`."""
        rot = euler_matrix(euler_deg)
        return MeshData(self.vertices @ rot.T + np.asarray(pos, float), self.faces, self.normals @ rot.T, self.uvs)

    def scaled(self, factor: float) -> MeshData:
        """The mesh scaled uniformly about the origin (texture coordinates scale along)."""
        return MeshData(self.vertices * factor, self.faces, self.normals, self.uvs)


def euler_matrix(euler_deg: Sequence[float]) -> np.ndarray:
    """Rotation matrix of extrinsic x, then y, then z rotations (degrees)."""
    ax, ay, az = (math.radians(a) for a in euler_deg)
    rx = np.array([[1, 0, 0], [0, math.cos(ax), -math.sin(ax)], [0, math.sin(ax), math.cos(ax)]])
    ry = np.array([[math.cos(ay), 0, math.sin(ay)], [0, 1, 0], [-math.sin(ay), 0, math.cos(ay)]])
    rz = np.array([[math.cos(az), -math.sin(az), 0], [math.sin(az), math.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _finish(vertices, faces, normals, uvs) -> MeshData:
    """Pack arrays and orient every face so its winding agrees with its vertex normals."""
    v = np.asarray(vertices, float).reshape(-1, 3)
    f = np.asarray(faces, np.int32).reshape(-1, 3)
    n = np.asarray(normals, float).reshape(-1, 3)
    n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    face_n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.linalg.norm(face_n, axis=1)
    f = f[area > 1e-14]
    face_n = face_n[area > 1e-14]
    flip = np.einsum("ij,ij->i", face_n, n[f].sum(axis=1)) < 0
    f[flip] = f[flip][:, ::-1]
    return MeshData(v, f, n, np.asarray(uvs, float).reshape(-1, 2))


def merge(meshes: Sequence[MeshData]) -> MeshData:
    """One mesh holding all of `meshes`."""
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes])
    return MeshData(
        np.concatenate([m.vertices for m in meshes]),
        np.concatenate([m.faces + off for m, off in zip(meshes, offsets)]).astype(np.int32),
        np.concatenate([m.normals for m in meshes]),
        np.concatenate([m.uvs for m in meshes]),
    )


def box(half: Sequence[float]) -> MeshData:
    """An axis-aligned box centred at the origin with half sizes `half`."""
    hx, hy, hz = (float(h) for h in half)
    verts, faces, normals, uvs = [], [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u_axis, v_axis = [a for a in range(3) if a != axis]
            base = len(verts)
            for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = [0.0, 0.0, 0.0]
                p[axis] = sign * (hx, hy, hz)[axis]
                p[u_axis] = su * (hx, hy, hz)[u_axis]
                p[v_axis] = sv * (hx, hy, hz)[v_axis]
                verts.append(p)
                nrm = [0.0, 0.0, 0.0]
                nrm[axis] = sign
                normals.append(nrm)
                uvs.append([p[u_axis] / TEXTURE_PERIOD, p[v_axis] / TEXTURE_PERIOD])
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return _finish(verts, faces, normals, uvs)


def lathe(profile: Sequence[Sequence[float]], segments: int = 32, smooth: bool = False) -> MeshData:
    """Revolve a `(radius, z)` profile around the z axis.

    The profile outlines the solid's cross-section in the (r, z) half plane (either
    direction); it is closed back to its first point unless both ends lie on the
    axis. `smooth` averages normals at profile corners (spheres).
    """
    pts = np.asarray(profile, float)
    if len(pts) < 2 or np.any(pts[:, 0] < 0):
        raise ValueError("a lathe profile needs at least 2 points with radius >= 0")
    if _signed_area(pts) < 0:
        pts = pts[::-1]
    if not (pts[0, 0] < 1e-12 and pts[-1, 0] < 1e-12):
        pts = np.concatenate([pts, pts[:1]])
    seg_d = np.diff(pts, axis=0)
    seg_n = np.stack([seg_d[:, 1], -seg_d[:, 0]], axis=1)
    seg_n /= np.maximum(np.linalg.norm(seg_n, axis=1, keepdims=True), 1e-12)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg_d, axis=1))])
    if smooth:
        point_n = np.zeros_like(pts)
        point_n[:-1] += seg_n
        point_n[1:] += seg_n
        point_n /= np.maximum(np.linalg.norm(point_n, axis=1, keepdims=True), 1e-12)
    theta = np.linspace(0.0, 2 * math.pi, segments + 1)
    circumference = 2 * math.pi * max(float(pts[:, 0].max()), 1e-6)
    cos, sin = np.cos(theta), np.sin(theta)
    verts, faces, normals, uvs = [], [], [], []

    def ring(i: int, nrm: np.ndarray) -> int:
        base = len(verts)
        r, z = pts[i]
        for c, s, t in zip(cos, sin, theta):
            verts.append([r * c, r * s, z])
            normals.append([nrm[0] * c, nrm[0] * s, nrm[1]])
            uvs.append([t / (2 * math.pi) * circumference / TEXTURE_PERIOD, arc[i] / TEXTURE_PERIOD])
        return base

    for i in range(len(pts) - 1):
        a = ring(i, point_n[i] if smooth else seg_n[i])
        b = ring(i + 1, point_n[i + 1] if smooth else seg_n[i])
        for j in range(segments):
            if pts[i, 0] > 1e-12:
                faces.append([a + j, a + j + 1, b + j + 1])
            if pts[i + 1, 0] > 1e-12:
                faces.append([a + j, b + j + 1, b + j])
    return _finish(verts, faces, normals, uvs)


def cylinder(radius: float, half_height: float, segments: int = 32) -> MeshData:
    """An upright cylinder centred at the origin."""
    r, h = float(radius), float(half_height)
    return lathe([(0, -h), (r, -h), (r, h), (0, h)], segments)


def sphere(radius: float, segments: int = 32) -> MeshData:
    """A sphere centred at the origin."""
    phi = np.linspace(0.0, math.pi, segments // 2 + 1)
    profile = np.stack([radius * np.sin(phi), -radius * np.cos(phi)], axis=1)
    profile[0, 0] = profile[-1, 0] = 0.0
    return lathe(profile, segments, smooth=True)


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def triangulate(poly: np.ndarray) -> list[tuple[int, int, int]]:
    """Ear-clipping triangulation of a simple counter-clockwise polygon."""
    idx = list(range(len(poly)))
    tris: list[tuple[int, int, int]] = []

    def inside(p, a, b, c) -> bool:
        d1 = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        d2 = (c[0] - b[0]) * (p[1] - b[1]) - (c[1] - b[1]) * (p[0] - b[0])
        d3 = (a[0] - c[0]) * (p[1] - c[1]) - (a[1] - c[1]) * (p[0] - c[0])
        return d1 >= 0 and d2 >= 0 and d3 >= 0

    guard = 0
    while len(idx) > 3 and guard < 10 * len(poly) ** 2:
        guard += 1
        for k in range(len(idx)):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % len(idx)]
            a, b, c = poly[i0], poly[i1], poly[i2]
            if (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]) <= 1e-14:
                continue  # reflex or degenerate corner: not an ear
            if any(inside(poly[j], a, b, c) for j in idx if j not in (i0, i1, i2)):
                continue
            tris.append((i0, i1, i2))
            idx.pop(k)
            break
        else:
            raise ValueError("polygon is not simple (self-intersecting or repeated points)")
    tris.append((idx[0], idx[1], idx[2]))
    return tris


def extrude(polygon: Sequence[Sequence[float]], height: float) -> MeshData:
    """A prism: the simple 2D `polygon` (x, y) extruded from z = 0 to z = `height`."""
    poly = np.asarray(polygon, float)
    if len(poly) < 3:
        raise ValueError("a polygon needs at least 3 points")
    if _signed_area(poly) < 0:
        poly = poly[::-1]
    tris = triangulate(poly)
    verts, faces, normals, uvs = [], [], [], []
    for z, nz in ((0.0, -1.0), (float(height), 1.0)):
        base = len(verts)
        for x, y in poly:
            verts.append([x, y, z])
            normals.append([0, 0, nz])
            uvs.append([x / TEXTURE_PERIOD, y / TEXTURE_PERIOD])
        faces += [[base + a, base + b, base + c] for a, b, c in tris]
    perimeter = 0.0
    for k in range(len(poly)):
        p0, p1 = poly[k], poly[(k + 1) % len(poly)]
        d = p1 - p0
        length = float(np.linalg.norm(d))
        nrm = [d[1], -d[0], 0.0]
        base = len(verts)
        for (x, y), u in ((p0, perimeter), (p1, perimeter + length)):
            for z in (0.0, float(height)):
                verts.append([x, y, z])
                normals.append(nrm)
                uvs.append([u / TEXTURE_PERIOD, z / TEXTURE_PERIOD])
        faces += [[base, base + 2, base + 3], [base, base + 3, base + 1]]
        perimeter += length
    return _finish(verts, faces, normals, uvs)


def tube(path: Sequence[Sequence[float]], radii: Sequence[float], segments: int = 16) -> MeshData:
    """A circle of radius `radii[i]` swept along the 3D polyline `path`, ends capped."""
    p = np.asarray(path, float)
    r = np.broadcast_to(np.asarray(radii, float), (len(p),))
    if len(p) < 2:
        raise ValueError("a tube path needs at least 2 points")
    tangents = np.gradient(p, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    phi = np.linspace(0.0, 2 * math.pi, segments + 1)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    verts, faces, normals, uvs = [], [], [], []
    n1 = np.cross(tangents[0], ref)
    for i in range(len(p)):
        # Parallel transport of the ring frame: no twist, no flip where the path turns.
        n1 = n1 - np.dot(n1, tangents[i]) * tangents[i]
        n1 /= np.linalg.norm(n1)
        n2 = np.cross(tangents[i], n1)
        for t in phi:
            d = math.cos(t) * n1 + math.sin(t) * n2
            verts.append(p[i] + r[i] * d)
            normals.append(d)
            uvs.append([t * float(r.max()) / TEXTURE_PERIOD, arc[i] / TEXTURE_PERIOD])
    ring = segments + 1
    for i in range(len(p) - 1):
        for j in range(segments):
            a, b = i * ring + j, (i + 1) * ring + j
            faces += [[a, a + 1, b + 1], [a, b + 1, b]]
    for i, sign in ((0, -1.0), (len(p) - 1, 1.0)):
        centre = len(verts)
        verts.append(p[i])
        normals.append(sign * tangents[i])
        uvs.append([0.0, 0.0])
        rim = []
        for j in range(segments):
            rim.append(len(verts))
            verts.append(verts[i * ring + j])
            normals.append(sign * tangents[i])
            uvs.append(list(np.asarray(verts[i * ring + j])[:2] / TEXTURE_PERIOD))
        faces += [[centre, rim[j], rim[(j + 1) % segments]] for j in range(segments)]
    return _finish(verts, faces, normals, uvs)


def load_mesh_file(path: Path) -> MeshData:
    """Read an OBJ or STL file (through MuJoCo's parser) as a flat-shaded `MeshData`.

    Raises `GcmpError` naming the file when it is missing or not a readable mesh.
    """
    from gcmp.data_gen.render import mujoco  # render.py selects the offscreen GL backend first

    path = Path(path)
    if not path.is_file():
        raise GcmpError(f"mesh file not found: {path}")
    if path.suffix.lower() not in (".obj", ".stl"):
        raise GcmpError(f"{path}: not a mesh file (expected .obj or .stl)")
    spec = mujoco.MjSpec()
    mesh = spec.add_mesh(name="user", file=str(path.resolve()))
    mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="user")
    try:
        model = spec.compile()
    except Exception as exc:  # MuJoCo raises ValueError with its own parser message
        raise GcmpError(f"{path}: not a valid mesh file ({str(exc).strip().splitlines()[0]})") from None
    start, count = model.mesh_vertadr[0], model.mesh_vertnum[0]
    fstart, fcount = model.mesh_faceadr[0], model.mesh_facenum[0]
    verts = model.mesh_vert[start:start + count].astype(float)
    faces = model.mesh_face[fstart:fstart + fcount]
    # MuJoCo moved the vertices to the mesh's inertial frame; undo that to keep the file's frame.
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, model.mesh_quat[0])
    verts = verts @ rot.reshape(3, 3).T + model.mesh_pos[0]
    return flat_shaded(verts, faces)


def flat_shaded(vertices: np.ndarray, faces: np.ndarray) -> MeshData:
    """A mesh with one vertex per face corner, face normals and box-projected texture coordinates."""
    tri = np.asarray(vertices, float)[np.asarray(faces)]  # (F, 3, 3)
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.maximum(np.linalg.norm(face_n, axis=1, keepdims=True), 1e-12)
    dominant = np.abs(face_n).argmax(axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[dominant]  # drop the dominant axis
    uv = np.take_along_axis(tri, np.repeat(keep[:, None, :], 3, axis=1), axis=2) / TEXTURE_PERIOD
    count = len(tri)
    return MeshData(
        tri.reshape(-1, 3),
        np.arange(3 * count, dtype=np.int32).reshape(count, 3),
        np.repeat(face_n, 3, axis=0),
        uv.reshape(-1, 2),
    )


# 2D outlines (counter-clockwise or not: `extrude` orients them).


def regular_polygon(sides: int, radius: float, rotation_deg: float = 90.0) -> np.ndarray:
    """A regular polygon with a vertex at `rotation_deg`."""
    t = np.radians(rotation_deg) + 2 * math.pi * np.arange(sides) / sides
    return radius * np.stack([np.cos(t), np.sin(t)], axis=1)


def star_polygon(points: int, outer: float, inner: float) -> np.ndarray:
    """A star with `points` tips at radius `outer` and notches at `inner`."""
    t = math.pi / 2 + math.pi * np.arange(2 * points) / points
    r = np.where(np.arange(2 * points) % 2 == 0, outer, inner)
    return np.stack([r * np.cos(t), r * np.sin(t)], axis=1)


def heart_polygon(size: float, samples: int = 48) -> np.ndarray:
    """The classic parametric heart, `size` metres across."""
    t = np.linspace(0, 2 * math.pi, samples, endpoint=False)
    x = 16 * np.sin(t) ** 3
    y = 13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t)
    return np.stack([x, y], axis=1) * (size / 32.0)


def cross_polygon(arm: float, half_width: float) -> np.ndarray:
    """A plus sign whose arms reach `arm` from the centre and are 2 * `half_width` wide."""
    a, w = arm, half_width
    return np.array([[w, w], [w, a], [-w, a], [-w, w], [-a, w], [-a, -w], [-w, -w], [-w, -a], [w, -a], [w, -w], [a, -w], [a, w]])


def arch_polygon(width: float, height: float, radius: float, samples: int = 16) -> np.ndarray:
    """A rectangle `width` x `height` with a half-disc of `radius` cut from the middle of its base."""
    w = width / 2
    t = np.linspace(math.pi, 0.0, samples)
    arc = np.stack([radius * np.cos(t), radius * np.sin(t)], axis=1)
    return np.concatenate([[[-w, 0.0]], arc, [[w, 0.0], [w, height], [-w, height]]])
