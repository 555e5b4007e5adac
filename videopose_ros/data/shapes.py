"""Simple-shape stand-ins for the 21 YCB-Video objects, with exact ray intersection and surface sampling.

Each object is a union of primitives (boxes, elliptic cylinders, ellipsoids) in its own frame,
sized like the real object, with its origin near the object's centre. The renderer intersects
camera rays with them analytically, so depth and labels are exact; ``sample_surface`` draws
points on the union's outer surface for ``models/<name>/points.xyz`` and for tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

from videopose_ros.geometry import rotation_about_axis

PrimitiveKind = Literal["box", "cylinder", "ellipsoid"]

YCB_CLASSES: tuple[str, ...] = (
    "002_master_chef_can", "003_cracker_box", "004_sugar_box", "005_tomato_soup_can",
    "006_mustard_bottle", "007_tuna_fish_can", "008_pudding_box", "009_gelatin_box",
    "010_potted_meat_can", "011_banana", "019_pitcher_base", "021_bleach_cleanser", "024_bowl",
    "025_mug", "035_power_drill", "036_wood_block", "037_scissors", "040_large_marker",
    "051_large_clamp", "052_extra_large_clamp", "061_foam_brick",
)


@dataclass(frozen=True)
class Primitive:
    """A box (half extents), an elliptic cylinder along local z (rx, ry, half height) or an ellipsoid
    (semi-axes), placed in the object frame by ``rotation`` (local -> object) and ``offset``."""

    kind: PrimitiveKind
    size: tuple[float, float, float]
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """Object-frame points (N, 3) in this primitive's frame."""
        return (points - np.asarray(self.offset)) @ self.rotation

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether object-frame points lie strictly inside, ``margin`` metres from the surface."""
        p = self.to_local(points)
        s = np.asarray(self.size)
        if self.kind == "box":
            return np.all(np.abs(p) < s - margin, axis=1)
        if self.kind == "ellipsoid":
            return np.sum((p / (s - margin)) ** 2, axis=1) < 1.0
        radial = (p[:, 0] / (s[0] - margin)) ** 2 + (p[:, 1] / (s[1] - margin)) ** 2
        return (radial < 1.0) & (np.abs(p[:, 2]) < s[2] - margin)

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry distance t (N,) along rays origin + t * dir (inf on a miss) and the unit normal
        there (N, 3), both with object-frame origin (3,) and directions (N, 3)."""
        o = self.to_local(origin[None, :])[0]
        d = dirs @ self.rotation
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t, n_local = _INTERSECTORS[self.kind](o, d, np.asarray(self.size, dtype=np.float64))
        return t, n_local @ self.rotation.T

    def area(self) -> float:
        """Surface area (m^2), used to spread surface samples evenly."""
        a, b, c = self.size
        if self.kind == "box":
            return 8.0 * (a * b + b * c + a * c)
        if self.kind == "cylinder":
            return 2.0 * np.pi * a * b + _cylinder_side_area(np.asarray(self.size))
        p = 1.6075  # Knud Thomsen's approximation
        return 4.0 * np.pi * (((a * b) ** p + (a * c) ** p + (b * c) ** p) / 3.0) ** (1.0 / p)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` points (object frame) spread evenly over this primitive's own surface."""
        s = np.asarray(self.size)
        if self.kind == "box":
            face_areas = np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]]).repeat(2)
            face = rng.choice(6, size=n, p=face_areas / face_areas.sum())
            p = rng.uniform(-1.0, 1.0, size=(n, 3)) * s
            axis = face // 2
            p[np.arange(n), axis] = np.where(face % 2 == 0, -1.0, 1.0) * s[axis]
        elif self.kind == "cylinder":
            side, cap = _cylinder_side_area(s), np.pi * s[0] * s[1]
            on_side = rng.random(n) < side / (side + 2 * cap)
            p = _sample_elliptic_disc(rng, n, s[0], s[1], s[2])
            ring = _sample_ellipse_by_arc(rng, int(on_side.sum()), s[0], s[1])
            p[on_side, :2] = ring
            p[on_side, 2] = rng.uniform(-s[2], s[2], size=int(on_side.sum()))
        else:
            p = _sample_ellipsoid(rng, n, s)
        return p @ self.rotation.T + np.asarray(self.offset)


def _box_intersect(o: np.ndarray, d: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t1 = (-s - o) / d
    t2 = (s - o) / d
    t_near = np.fmin(t1, t2)  # fmin / fmax skip the NaN of a ray parallel to a face on its plane
    t_in = np.fmax.reduce(t_near, axis=1)
    t_out = np.fmin.reduce(np.fmax(t1, t2), axis=1)
    axis = np.argmax(t_near == t_in[:, None], axis=1)
    hit = (t_in <= t_out) & (t_in > 0)
    normal = np.zeros_like(d)
    rows = np.arange(len(d))
    normal[rows, axis] = -np.sign(d[rows, axis])
    return np.where(hit, t_in, np.inf), normal


def _quadratic_entry(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    disc = b * b - 4 * a * c
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def _ellipsoid_intersect(o: np.ndarray, d: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    os_, ds = o / s, d / s
    t = _quadratic_entry(np.sum(ds * ds, axis=1), 2 * ds @ os_, np.full(len(d), os_ @ os_ - 1.0))
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    normal = p / (s * s)
    return t, normal / np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-12)


def _cylinder_intersect(o: np.ndarray, d: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rx, ry, h = s
    ox, oy, dx, dy = o[0] / rx, o[1] / ry, d[:, 0] / rx, d[:, 1] / ry
    t_side = _quadratic_entry(dx * dx + dy * dy, 2 * (ox * dx + oy * dy), np.full(len(d), ox * ox + oy * oy - 1))
    z_side = o[2] + np.where(np.isfinite(t_side), t_side, 0.0) * d[:, 2]
    t_side = np.where(np.abs(z_side) <= h, t_side, np.inf)
    cap_z = np.where(o[2] > 0, h, -h)  # the camera sees at most the cap on its side
    t_cap = (cap_z - o[2]) / d[:, 2]
    cx, cy = ox + t_cap * dx, oy + t_cap * dy
    t_cap = np.where((t_cap > 0) & (cx * cx + cy * cy <= 1.0), t_cap, np.inf)
    use_cap = t_cap < t_side
    t = np.where(use_cap, t_cap, t_side)
    p = o + np.where(np.isfinite(t), t, 0.0)[:, None] * d
    side_normal = np.stack([p[:, 0] / rx**2, p[:, 1] / ry**2, np.zeros(len(d))], axis=1)
    side_normal /= np.maximum(np.linalg.norm(side_normal, axis=1, keepdims=True), 1e-12)
    cap_normal = np.broadcast_to(np.array([0.0, 0.0, np.sign(cap_z)]), side_normal.shape)
    return t, np.where(use_cap[:, None], cap_normal, side_normal)


_INTERSECTORS = {"box": _box_intersect, "ellipsoid": _ellipsoid_intersect, "cylinder": _cylinder_intersect}


def _cylinder_side_area(s: np.ndarray) -> float:
    """Side area of an elliptic cylinder (rx, ry, half height), Ramanujan's perimeter times height."""
    a, b = s[0], s[1]
    return float(np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b))) * 2 * s[2])


def _sample_elliptic_disc(rng: np.random.Generator, n: int, a: float, b: float, h: float) -> np.ndarray:
    r = np.sqrt(rng.random(n))
    phi = rng.uniform(0, 2 * np.pi, n)
    z = np.where(rng.random(n) < 0.5, -h, h)
    return np.stack([a * r * np.cos(phi), b * r * np.sin(phi), z], axis=1)


def _sample_ellipse_by_arc(rng: np.random.Generator, n: int, a: float, b: float) -> np.ndarray:
    """Points on an ellipse, uniform in arc length (rejection on the speed of the parametrisation)."""
    out = np.empty((0, 2))
    while len(out) < n:
        phi = rng.uniform(0, 2 * np.pi, 2 * n + 16)
        speed = np.hypot(a * np.sin(phi), b * np.cos(phi))
        keep = rng.random(phi.size) < speed / max(a, b)
        out = np.concatenate([out, np.stack([a * np.cos(phi[keep]), b * np.sin(phi[keep])], axis=1)])
    return out[:n]


def _sample_ellipsoid(rng: np.random.Generator, n: int, s: np.ndarray) -> np.ndarray:
    """Points uniform in area on an ellipsoid: sphere points kept in proportion to the area stretch."""
    out = np.empty((0, 3))
    while len(out) < n:
        u = rng.normal(size=(2 * n + 16, 3))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        stretch = np.sqrt(np.sum((u * np.array([s[1] * s[2], s[0] * s[2], s[0] * s[1]])) ** 2, axis=1))
        keep = rng.random(len(u)) < stretch / np.max([s[1] * s[2], s[0] * s[2], s[0] * s[1]])
        out = np.concatenate([out, u[keep] * s])
    return out[:n]


@dataclass(frozen=True)
class Appearance:
    """Procedural albedo: a base colour and a pattern in a second colour. Objects whose real
    texture has no symmetry (``symmetric=False``) also get a marker patch at a fixed place and a
    brightness gradient along a direction no shape symmetry preserves, so that no rotation that
    maps the shape onto itself leaves it looking the same. Symmetric objects get patterns that
    their shape's symmetries leave unchanged."""

    base: tuple[float, float, float]
    second: tuple[float, float, float]
    pattern: Literal["plain", "stripes", "bands", "checker", "label", "grain", "rings"]
    frequency: float = 40.0
    marker: tuple[float, float, float] | None = None  # object-frame point the marker is centred on
    marker_radius: float = 0.02
    symmetric: bool = False


@dataclass(frozen=True)
class ClassShape:
    name: str
    primitives: tuple[Primitive, ...]
    appearance: Appearance

    def intersect(self, origin: np.ndarray, dirs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Entry distance and normal of rays against the union of the primitives."""
        best_t = np.full(len(dirs), np.inf)
        best_n = np.zeros((len(dirs), 3))
        for prim in self.primitives:
            t, n = prim.intersect(origin, dirs)
            closer = t < best_t
            best_t = np.where(closer, t, best_t)
            best_n[closer] = n[closer]
        return best_t, best_n

    @cached_property
    def bounds(self) -> np.ndarray:
        """Axis-aligned bounding box corners (8, 3) in the object frame, with a 2 mm margin."""
        pts = np.concatenate([p.sample(400, np.random.default_rng(0)) for p in self.primitives])
        lo, hi = pts.min(axis=0) - 0.002, pts.max(axis=0) + 0.002
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])

    def surface_area(self) -> float:
        return float(sum(p.area() for p in self.primitives))

    def sample_surface(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """About ``n`` points on the outer surface: samples of each primitive that lie inside another
        primitive are dropped, so the points describe what a camera can see."""
        areas = np.array([p.area() for p in self.primitives])
        counts = np.maximum(1, np.round(n * areas / areas.sum()).astype(int))
        kept = []
        for i, (prim, count) in enumerate(zip(self.primitives, counts, strict=True)):
            pts = prim.sample(int(count), rng)
            inside = np.zeros(len(pts), dtype=bool)
            for j, other in enumerate(self.primitives):
                if j != i:
                    inside |= other.contains(pts, margin=1e-6)
            kept.append(pts[~inside])
        return np.concatenate(kept)


def _rot(axis: str, degrees: float) -> np.ndarray:
    return rotation_about_axis({"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}[axis], np.radians(degrees))


def _box(hx: float, hy: float, hz: float, offset=(0.0, 0.0, 0.0), rotation=None) -> Primitive:
    return Primitive("box", (hx, hy, hz), offset, np.eye(3) if rotation is None else rotation)


def _cyl(rx: float, ry: float, hz: float, offset=(0.0, 0.0, 0.0), rotation=None) -> Primitive:
    return Primitive("cylinder", (rx, ry, hz), offset, np.eye(3) if rotation is None else rotation)


def _ell(a: float, b: float, c: float, offset=(0.0, 0.0, 0.0), rotation=None) -> Primitive:
    return Primitive("ellipsoid", (a, b, c), offset, np.eye(3) if rotation is None else rotation)


def _shapes() -> dict[str, ClassShape]:
    """Real object sizes (metres, from the YCB object set) approximated with primitives."""
    A = Appearance
    defs: dict[str, tuple[tuple[Primitive, ...], Appearance]] = {
        "002_master_chef_can": ((_cyl(0.051, 0.051, 0.0695),),
                                A((0.15, 0.30, 0.65), (0.85, 0.80, 0.70), "label", 30, (0.051, 0.0, 0.02))),
        "003_cracker_box": ((_box(0.030, 0.079, 0.105),),
                            A((0.80, 0.12, 0.10), (0.95, 0.85, 0.20), "checker", 25, (0.03, 0.03, 0.06))),
        "004_sugar_box": ((_box(0.019, 0.0445, 0.0875),),
                          A((0.95, 0.92, 0.60), (0.20, 0.35, 0.80), "stripes", 60, (0.019, 0.0, 0.05))),
        "005_tomato_soup_can": ((_cyl(0.033, 0.033, 0.0505),),
                                A((0.80, 0.10, 0.12), (0.95, 0.95, 0.92), "label", 40, (0.033, 0.0, 0.0))),
        "006_mustard_bottle": ((_ell(0.029, 0.0475, 0.075, (0, 0, -0.018)), _cyl(0.013, 0.013, 0.02, (0, 0.015, 0.07))),
                               A((0.95, 0.80, 0.05), (0.20, 0.25, 0.70), "bands", 30, (0.029, 0.0, -0.01))),
        "007_tuna_fish_can": ((_cyl(0.0425, 0.0425, 0.0165),),
                              A((0.70, 0.70, 0.72), (0.15, 0.25, 0.55), "label", 50, (0.0425, 0.0, 0.0), 0.012)),
        "008_pudding_box": ((_box(0.0175, 0.055, 0.0445),),
                            A((0.55, 0.30, 0.15), (0.95, 0.90, 0.85), "stripes", 45, (0.0175, 0.02, 0.02), 0.015)),
        "009_gelatin_box": ((_box(0.014, 0.0425, 0.0365),),
                            A((0.85, 0.20, 0.45), (0.95, 0.95, 0.95), "checker", 60, (0.014, 0.02, 0.015), 0.012)),
        "010_potted_meat_can": ((_box(0.025, 0.0485, 0.041),),
                                A((0.20, 0.30, 0.70), (0.90, 0.85, 0.30), "bands", 50, (0.025, 0.02, 0.02), 0.015)),
        "011_banana": ((_ell(0.018, 0.05, 0.017, (0, -0.06, 0.012), _rot("z", -20)), _ell(0.02, 0.05, 0.018),
                        _ell(0.018, 0.05, 0.017, (0, 0.06, 0.012), _rot("z", 20))),
                       A((0.95, 0.85, 0.20), (0.40, 0.30, 0.10), "grain", 20, (0.0, 0.10, 0.02), 0.012)),
        "019_pitcher_base": ((_cyl(0.054, 0.054, 0.1175), _box(0.012, 0.03, 0.06, (0.062, 0.0, 0.03))),
                             A((0.15, 0.35, 0.75), (0.10, 0.20, 0.50), "bands", 20, (-0.054, 0.0, 0.05), 0.025)),
        "021_bleach_cleanser": ((_box(0.0325, 0.049, 0.095, (0, 0, -0.025)), _cyl(0.018, 0.018, 0.03, (0, 0.02, 0.1))),
                                A((0.95, 0.95, 0.95), (0.15, 0.30, 0.80), "bands", 25, (0.0325, 0.0, -0.02), 0.025)),
        "024_bowl": ((_ell(0.0795, 0.0795, 0.0265),),
                     A((0.80, 0.12, 0.12), (0.90, 0.35, 0.30), "rings", 120, symmetric=True)),
        "025_mug": ((_cyl(0.04, 0.04, 0.041), _box(0.008, 0.012, 0.025, (0.048, 0.0, 0.0))),
                    A((0.75, 0.10, 0.10), (0.95, 0.95, 0.95), "bands", 40, (-0.04, 0.0, 0.01), 0.015)),
        "035_power_drill": ((_box(0.093, 0.029, 0.03, (0.0, 0.0, 0.06)),
                             _box(0.025, 0.025, 0.065, (-0.035, 0.0, -0.035)),
                             _cyl(0.012, 0.012, 0.02, (0.113, 0.0, 0.06), _rot("y", 90))),
                            A((0.15, 0.15, 0.15), (0.90, 0.60, 0.10), "stripes", 20, (0.05, 0.029, 0.06), 0.02)),
        "036_wood_block": ((_box(0.0425, 0.0425, 0.1),),
                           A((0.75, 0.60, 0.40), (0.60, 0.45, 0.28), "grain", 60, symmetric=True)),
        "037_scissors": ((_box(0.05, 0.008, 0.005, (0.05, 0.0, 0.0)), _ell(0.03, 0.022, 0.007, (-0.03, 0.022, 0.0)),
                          _ell(0.03, 0.022, 0.007, (-0.03, -0.022, 0.0))),
                         A((0.75, 0.75, 0.78), (0.20, 0.35, 0.80), "plain", 0, (-0.03, 0.022, 0.007), 0.02)),
        "040_large_marker": ((_cyl(0.009, 0.009, 0.0605),),
                             A((0.92, 0.92, 0.92), (0.10, 0.10, 0.10), "label", 40, (0.009, 0.0, 0.03), 0.008)),
        "051_large_clamp": ((_box(0.06, 0.012, 0.018, (0.0, 0.06, 0.0)), _box(0.012, 0.06, 0.018),
                             _box(0.05, 0.012, 0.018, (0.0, -0.06, 0.0))),
                            A((0.12, 0.12, 0.12), (0.12, 0.12, 0.12), "plain", symmetric=True)),
        "052_extra_large_clamp": ((_box(0.08, 0.015, 0.0185, (0.0, 0.08, 0.0)), _box(0.015, 0.08, 0.0185),
                                   _box(0.07, 0.015, 0.0185, (0.0, -0.08, 0.0))),
                                  A((0.16, 0.19, 0.27), (0.16, 0.19, 0.27), "plain", symmetric=True)),
        "061_foam_brick": ((_box(0.025, 0.0375, 0.025),),
                           A((0.85, 0.20, 0.15), (0.85, 0.20, 0.15), "plain", symmetric=True)),
    }
    return {name: ClassShape(name, prims, app) for name, (prims, app) in defs.items()}


CLASS_SHAPES: dict[str, ClassShape] = _shapes()


#: A direction no symmetry of the shapes preserves (they are symmetric about the object axes only).
_SIDE_AXIS = np.array([0.36, 0.48, 0.80])


def class_extents() -> dict[str, np.ndarray]:
    """Each class's size (x, y, z, metres): the synthetic shapes are built at the real objects' sizes."""
    return {name: np.ptp(shape.bounds, axis=0) for name, shape in CLASS_SHAPES.items()}


def albedo(shape: ClassShape, points: np.ndarray) -> np.ndarray:
    """Surface colour (N, 3) in [0, 1] at object-frame surface points, from the class appearance."""
    app = shape.appearance
    base, second = np.asarray(app.base), np.asarray(app.second)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    f = app.frequency
    if app.pattern == "stripes":
        mix = (np.sin(f * (y + 0.5 * z)) > 0.3).astype(float)
    elif app.pattern == "bands":
        mix = (np.sin(f * z) > 0.0).astype(float)
    elif app.pattern == "checker":
        mix = ((np.floor(f * x / np.pi) + np.floor(f * y / np.pi) + np.floor(f * z / np.pi)) % 2).astype(float)
    elif app.pattern == "label":  # a printed label: a helical band, different at every azimuth
        mix = (np.sin(np.arctan2(y, x) + f * z) > 0.2).astype(float)
    elif app.pattern == "grain" and app.symmetric:  # unchanged by half turns and by quarter turns about z
        mix = 0.5 + 0.5 * np.sin(f * np.abs(z) + 3 * np.sin(11 * (np.abs(x) + np.abs(y))))
    elif app.pattern == "grain":
        mix = 0.5 + 0.5 * np.sin(f * x + 3 * np.sin(11 * z + 7 * y))
    elif app.pattern == "rings":  # unchanged by any rotation about z
        mix = (np.sin(f * np.hypot(x, y)) > 0).astype(float)
    else:
        mix = np.zeros(len(points))
    colour = base * (1 - mix[:, None]) + second * mix[:, None]
    if app.marker is not None:
        near = np.linalg.norm(points - np.asarray(app.marker), axis=1) < app.marker_radius
        colour[near] = 1.0 - base
    if not app.symmetric:
        side = np.tanh(points @ _SIDE_AXIS / 0.02)[:, None]  # -1 .. 1 across the object
        colour = np.clip(colour * (0.8 + 0.2 * side) + 0.1 * side, 0.0, 1.0)
    return colour
