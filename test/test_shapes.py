"""The stand-in shapes: exact ray hits, outer-surface samples, and textures that break (or keep)
the symmetry the way the real objects do."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from videopose_ros.data.shapes import CLASS_SHAPES, YCB_CLASSES, Primitive, albedo
from videopose_ros.geometry import rotation_about_axis
from videopose_ros.metrics import SYMMETRIC_CLASSES


@pytest.mark.parametrize(
    ("kind", "size", "direction", "expected_t", "expected_normal"),
    [
        ("box", (0.1, 0.2, 0.3), (0, 0, 1), 1.0 - 0.3, (0, 0, -1)),
        ("box", (0.1, 0.2, 0.3), (1, 0, 0), 1.0 - 0.1, (-1, 0, 0)),
        ("cylinder", (0.05, 0.08, 0.2), (0, 1, 0), 1.0 - 0.08, (0, -1, 0)),
        ("cylinder", (0.05, 0.08, 0.2), (0, 0, 1), 1.0 - 0.2, (0, 0, -1)),
        ("ellipsoid", (0.05, 0.08, 0.2), (0, 0, 1), 1.0 - 0.2, (0, 0, -1)),
        ("ellipsoid", (0.05, 0.08, 0.2), (1, 0, 0), 1.0 - 0.05, (-1, 0, 0)),
    ],
)
def test_primitive_hit_distance_and_normal(kind, size, direction, expected_t, expected_normal) -> None:
    prim = Primitive(kind, size)
    d = np.asarray(direction, dtype=float)
    t, n = prim.intersect(-d, d[None, :])  # from 1 m away, straight at the centre
    assert t[0] == pytest.approx(expected_t, abs=1e-12)
    np.testing.assert_allclose(n[0], expected_normal, atol=1e-12)
    side = np.cross(d, [0.3, 0.4, 0.5])
    miss, _ = prim.intersect(-d + side / np.linalg.norm(side), d[None, :])  # passes 1 m to the side
    assert np.isinf(miss[0])


def test_placed_primitive_hits_where_its_offset_and_rotation_put_it() -> None:
    quarter = rotation_about_axis((0, 0, 1), 0.5 * np.pi)
    prim = Primitive("box", (0.1, 0.02, 0.02), offset=(0.0, 0.3, 0.0), rotation=quarter)
    # rotated a quarter turn about z, its long side lies along y: seen from +x, the near face is 0.02 away
    t, n = prim.intersect(np.array([1.0, 0.3, 0.0]), np.array([[-1.0, 0.0, 0.0]]))
    assert t[0] == pytest.approx(1.0 - 0.02) and np.allclose(n[0], [1, 0, 0])


@pytest.mark.parametrize("name", YCB_CLASSES)
def test_surface_samples_are_on_the_outer_surface(name: str) -> None:
    shape = CLASS_SHAPES[name]
    points = shape.sample_surface(2000, np.random.default_rng(0))
    inside_any = np.zeros(len(points), dtype=bool)
    for prim in shape.primitives:
        inside_any |= prim.contains(points, margin=1e-5)
    assert not inside_any.any()
    assert len(points) > 0.8 * 2000


def _shape_symmetries(name: str) -> list[np.ndarray]:
    """Rotations among half / quarter / odd turns about the object axes that map the shape onto itself."""
    shape = CLASS_SHAPES[name]
    rng = np.random.default_rng(1)
    tree = cKDTree(shape.sample_surface(int(shape.surface_area() * 1e6), rng))
    points = shape.sample_surface(1500, rng)
    found = []
    for axis in ((1, 0, 0), (0, 1, 0), (0, 0, 1)):
        for degrees in (37, 90, 180):
            R = rotation_about_axis(axis, np.radians(degrees))
            if tree.query(points @ R.T)[0].max() < 2e-3:
                found.append(R)
    return found


@pytest.mark.parametrize("name", YCB_CLASSES)
def test_textures_break_the_shape_symmetry_unless_the_object_is_symmetric(name: str) -> None:
    shape = CLASS_SHAPES[name]
    points = shape.sample_surface(3000, np.random.default_rng(2))
    colours = albedo(shape, points)
    for R in _shape_symmetries(name):
        # rotated by R, the object shows at point q the colour of R^T q
        changed = (np.abs(colours - albedo(shape, points @ R)).max(axis=1) > 0.1).mean()
        if name in SYMMETRIC_CLASSES:
            assert changed == 0.0, name
        else:
            assert changed > 0.15, (name, changed)
    if name in SYMMETRIC_CLASSES:
        assert _shape_symmetries(name), f"{name} should have a shape symmetry"


def test_every_class_looks_different() -> None:
    looks = {(shape.appearance.base, shape.appearance.second, shape.appearance.pattern)
             for shape in CLASS_SHAPES.values()}
    assert len(looks) == len(YCB_CLASSES)
