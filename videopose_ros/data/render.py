"""Exact ray-cast rendering of simple-shape scenes on a textured table.

One ray per pixel centre (pixel (row i, column j) looks along K^-1 [j, i, 1]), so a hit at
distance t along that ray has depth z = t exactly. Objects are intersected only inside the image
rectangle their bounding box projects to, which keeps a frame to a few tens of milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from videopose_ros.data.shapes import ClassShape, albedo
from videopose_ros.geometry import compose, project, transform_points

TABLE_HALF_EXTENT = (0.8, 0.6)  # metres, the table top is z = 0 in the world frame
FLOOR_HEIGHT = -0.75
BACKGROUND_RGB = (0.55, 0.57, 0.60)


@dataclass(frozen=True)
class SceneObject:
    class_id: int  # 1-based, the line of classes.txt
    shape: ClassShape
    object_to_world: np.ndarray  # 4 x 4


@dataclass(frozen=True)
class Lighting:
    direction: np.ndarray  # unit vector towards the light, camera frame
    ambient: float
    diffuse: float
    exposure: float  # overall gain


@dataclass
class Rendering:
    rgb: np.ndarray  # H x W x 3 uint8
    depth: np.ndarray  # H x W float64 metres, 0 where no surface
    label: np.ndarray  # H x W uint8 class ids
    visible_pixels: np.ndarray  # per object, pixels where it is the nearest surface
    extents: np.ndarray  # per object x1 y1 x2 y2 of its visible pixels (inclusive), NaN if none
    silhouette_pixels: np.ndarray  # per object, pixels it would cover alone (inside the image)


def _value_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """Smooth tileable noise in [0, 1]: random lattice values, bicubically upsampled."""
    lattice = np.pad(rng.random((cells, cells)).astype(np.float32), 2, mode="wrap")  # wrap: seamless tiles
    cell = size // cells
    big = cv2.resize(lattice, ((cells + 4) * cell, (cells + 4) * cell), interpolation=cv2.INTER_CUBIC)
    tile = big[2 * cell : (cells + 2) * cell, 2 * cell : (cells + 2) * cell]
    return np.clip(cv2.resize(tile, (size, size), interpolation=cv2.INTER_LINEAR), 0.0, 1.0)


def _to_uint8(image: np.ndarray) -> np.ndarray:
    return np.clip(np.round(image * 255.0), 0, 255).astype(np.uint8)


class TableTexture:
    """Wood-like table top and a tiled floor (8-bit, 1 mm texels), looked up by world (x, y)."""

    def __init__(self, rng: np.random.Generator, size: int = 1024, metres: float = 1.0) -> None:
        self.size, self.scale = size, size / metres
        grain = _value_noise(rng, size, 24)
        rings = 0.5 + 0.5 * np.sin(np.linspace(0, 60 * np.pi, size)[None, :] + 6 * grain)
        tint = np.array(rng.uniform([0.45, 0.30, 0.18], [0.70, 0.50, 0.32]))
        self.table = _to_uint8((0.75 + 0.25 * rings)[..., None] * tint)
        tiles = (np.indices((size, size)).sum(axis=0) // (size // 8)) % 2
        floor_tint = np.array(rng.uniform([0.35, 0.35, 0.35], [0.6, 0.6, 0.6]))
        self.floor = _to_uint8((0.8 + 0.2 * tiles + 0.1 * _value_noise(rng, size, 16))[..., None] * floor_tint)


class Renderer:
    """Renders scenes for one camera (intrinsics and image size fixed)."""

    def __init__(self, K: np.ndarray, width: int, height: int, texture: TableTexture) -> None:
        self.K, self.width, self.height, self.texture = np.asarray(K, np.float64), width, height, texture
        jj, ii = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
        self.rays = np.stack(
            [(jj - K[0, 2]) / K[0, 0], (ii - K[1, 2]) / K[1, 1], np.ones_like(jj)], axis=-1
        ).reshape(-1, 3)
        self._rays32 = self.rays.astype(np.float32)  # for the table and floor, where float32 is plenty
        # Sensor noise is drawn once; each frame adds a window of it at a random offset.
        self._noise = np.random.default_rng(0).standard_normal(4 * width * height, dtype=np.float32)

    def _crop(self, shape: ClassShape, object_to_cam: np.ndarray) -> np.ndarray:
        """Flat pixel indices of the image rectangle the object's bounding box projects to."""
        corners = transform_points(object_to_cam, shape.bounds)
        if np.any(corners[:, 2] < 0.01):
            rows, cols = (0, self.height), (0, self.width)
        else:
            uv = project(corners, self.K)
            cols = (max(int(np.floor(uv[:, 0].min())), 0), min(int(np.ceil(uv[:, 0].max())) + 1, self.width))
            rows = (max(int(np.floor(uv[:, 1].min())), 0), min(int(np.ceil(uv[:, 1].max())) + 1, self.height))
        if cols[0] >= cols[1] or rows[0] >= rows[1]:
            return np.empty(0, dtype=np.int64)
        ii, jj = np.meshgrid(np.arange(*rows), np.arange(*cols), indexing="ij")
        return (ii * self.width + jj).reshape(-1)

    def render(
        self,
        objects: list[SceneObject],
        world_to_cam: np.ndarray,
        lighting: Lighting,
        noise_sigma: float,
        rng: np.random.Generator,
    ) -> Rendering:
        """Ray cast one frame: table and floor first, then each object in its own image crop."""
        n_pix = self.width * self.height
        zbuf, colour = self._background(world_to_cam, lighting)
        owner = np.full(n_pix, -1, dtype=np.int16)  # index into objects, -1 table/background
        silhouettes = np.zeros(len(objects), dtype=np.int64)
        for k, obj in enumerate(objects):
            object_to_cam = compose(world_to_cam, obj.object_to_world)
            idx = self._crop(obj.shape, object_to_cam)
            if idx.size == 0:
                continue
            R, t = object_to_cam[:3, :3], object_to_cam[:3, 3]
            origin = -R.T @ t
            dirs = self.rays[idx] @ R
            dist, normal = obj.shape.intersect(origin, dirs)
            hit = np.isfinite(dist)
            silhouettes[k] = int(hit.sum())
            nearer = hit & (dist < zbuf[idx])
            sel = idx[nearer]
            zbuf[sel] = dist[nearer]
            owner[sel] = k
            surface = origin + dist[nearer, None] * dirs[nearer]
            colour[sel] = albedo(obj.shape, surface) * self._shade(normal[nearer] @ R.T, lighting)[:, None]

        extents = np.full((len(objects), 4), np.nan)
        for k in range(len(objects)):
            sel = np.flatnonzero(owner == k)
            if sel.size:
                rows, cols = np.divmod(sel, self.width)
                extents[k] = (cols.min(), rows[0], cols.max(), rows[-1])  # sel is sorted by row
        start = int(rng.integers(0, self._noise.size - colour.size))
        colour += self._noise[start : start + colour.size].reshape(colour.shape) * np.float32(noise_sigma)
        colour *= np.float32(255.0)
        colour += np.float32(0.5)
        rgb = np.clip(colour, 0, 255).astype(np.uint8).reshape(self.height, self.width, 3)
        lut = np.array([0] + [o.class_id for o in objects], dtype=np.uint8)
        label = lut[owner + 1].reshape(self.height, self.width)
        visible = np.bincount(owner.astype(np.int64) + 1, minlength=len(objects) + 1)[1:]
        depth = np.where(np.isfinite(zbuf), zbuf, 0.0).reshape(self.height, self.width)
        return Rendering(rgb, depth, label, visible, extents, silhouettes)

    def _background(self, world_to_cam: np.ndarray, lighting: Lighting) -> tuple[np.ndarray, np.ndarray]:
        """Depth (inf where nothing) and shaded colour of the table top, the floor around it and the
        far background, before any object. Both planes are intersected for the whole image at once
        and textured with ``cv2.remap``, cheaper than gathering pixels."""
        R, t = world_to_cam[:3, :3].astype(np.float32), world_to_cam[:3, 3].astype(np.float32)
        cam = -R.T @ t
        dirs = self._rays32 @ R  # world-frame ray directions, R^T d for each ray
        zbuf = np.full(dirs.shape[0], np.inf)
        colour = np.empty(dirs.shape, dtype=np.float32)
        colour[:] = np.float32(lighting.exposure) * np.asarray(BACKGROUND_RGB, dtype=np.float32)
        shape = (self.height, self.width)
        scale = np.float32(self.texture.scale)
        todo = np.ones(dirs.shape[0], dtype=bool)
        shade = np.float32(self._shade(R[:, 2][None, :].astype(np.float64), lighting)[0])  # world +z in camera
        hx, hy = TABLE_HALF_EXTENT
        for height, image, extent in ((0.0, self.texture.table, (hx, hy)), (FLOOR_HEIGHT, self.texture.floor, None)):
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                dist = (np.float32(height) - cam[2]) / dirs[:, 2]
                hit = todo & (dist > 0) & np.isfinite(dist)  # NaN and rays parallel to the plane drop out
                x = cam[0] + dist * dirs[:, 0]
                y = cam[1] + dist * dirs[:, 1]
                if extent is not None:
                    hit &= (np.abs(x) <= extent[0]) & (np.abs(y) <= extent[1])
            if not hit.any():
                continue
            map_x = (np.where(hit, x, 0.0) * scale).reshape(shape)
            map_y = (np.where(hit, y, 0.0) * scale).reshape(shape)
            texels = cv2.remap(image, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP).reshape(-1, 3)
            np.copyto(zbuf, dist, where=hit)
            np.copyto(colour, texels * (shade / np.float32(255.0)), where=hit[:, None])
            todo &= ~hit
            if not todo.any():
                break
        return zbuf, colour

    @staticmethod
    def _shade(normals: np.ndarray, lighting: Lighting) -> np.ndarray:
        """Lambertian shading factor per camera-frame normal (normals face the camera)."""
        cosine = np.maximum(normals @ lighting.direction, 0.0)
        return (lighting.exposure * (lighting.ambient + lighting.diffuse * cosine)).astype(np.float32)
