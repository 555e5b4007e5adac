"""The engine's plain data types: a frame in, an external 2D box, an object pose out, the engine's
settings. No torch here: message adapters, bag tools and ``videopose --help`` import this module
without paying for torch's import."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

FUSION_MODES = ("static", "none")
DEFAULT_MIN_AREA = 30  # label-head proposals: fewest pixels at the model input (320x240: a 6x5 patch)
# Share of each ROI's width and height added before the network. Training grows the ground-truth
# boxes by a random 0-20 % (clip.box_growth), so the network knows loose boxes; the tight ones of
# box.txt or the label head read as too small, and Tz (from the box's size) as too far. Chosen on
# validation seeds 12 and 32 (docs/results/roi_growth/).
DEFAULT_ROI_GROWTH = 0.06


@dataclass(frozen=True)
class ExternalBox:
    """A 2D detection from another detector: class name, box x1 y1 x2 y2 in the input image's
    pixels (edges: a box over pixels 10..20 is [9.5, 20.5]) and a score."""

    class_name: str
    box: np.ndarray
    score: float = 1.0


@dataclass
class EngineFrame:
    rgb: np.ndarray  # H x W x 3 uint8, RGB
    K: np.ndarray  # 3 x 3 of this image
    stamp: float  # seconds
    camera_pose: np.ndarray | None = None  # 4 x 4 world -> camera; None: no odometry
    boxes: list[ExternalBox] | None = None  # None: ROIs from the label head
    depth: np.ndarray | None = None  # H x W float32 metres registered to rgb, 0 = no reading; None: no depth


@dataclass(frozen=True)
class ObjectPose:
    class_id: int  # 1-based, the line of classes.txt
    class_name: str
    track_id: int  # stable while the object's memory lives
    rotation: np.ndarray  # 3 x 3, object -> camera
    quaternion: np.ndarray  # (w, x, y, z)
    translation: np.ndarray  # (3,) metres, camera frame
    box: np.ndarray  # (4,) x1 y1 x2 y2 in the input image's pixels (edges)
    score: float
    #: 6 x 6 covariance over x y z (m) and rotation about x y z (rad), camera frame, row-major as
    #: ROS's PoseWithCovariance; None where the pose is not an estimate (ground truth)
    covariance: np.ndarray | None = None

    @property
    def matrix(self) -> np.ndarray:
        out = np.eye(4)
        out[:3, :3], out[:3, 3] = self.rotation, self.translation
        return out


@dataclass(frozen=True)
class EngineConfig:
    min_score: float = 0.0  # proposals / external boxes below this are dropped
    max_gap_s: float = 1.0  # a longer gap between frames resets the memory
    max_absent: int = 5  # frames a track may be missing before its memory is dropped
    min_iou: float = 0.1  # box overlap that continues a track
    min_area: int = DEFAULT_MIN_AREA  # proposal components smaller than this (model-input pixels) are ignored
    max_per_class: int | None = 1  # proposals per class (YCB-Video shows each class once)
    roi_growth: float = DEFAULT_ROI_GROWTH  # ROIs grown by this share before the network (outputs keep the boxes)
    use_depth: bool = False  # measure the translation in the frame's depth image and refine with ICP
    fusion: str = "static"  # "static": fuse each track in the world frame when odometry is known; "none"
    depth: DepthConfig = field(default_factory=lambda: DepthConfig())
    fusion_settings: FusionConfig = field(default_factory=lambda: FusionConfig())
    uncertainty: UncertaintyModel = field(default_factory=lambda: UncertaintyModel())

    def __post_init__(self) -> None:
        if not 0.0 <= self.roi_growth <= 1.0:
            raise ValueError(f"roi_growth must lie in [0, 1], got {self.roi_growth}")
        if self.fusion not in FUSION_MODES:
            raise ValueError(f"fusion must be one of {', '.join(FUSION_MODES)}, got {self.fusion!r}")


@dataclass(frozen=True)
class DepthConfig:
    """The depth stage: which pixels count, and how long ICP may run."""

    min_pixels: int = 30  # fewer valid object pixels: keep the RGB estimate
    # True: the label head's mask inside the box where it has min_pixels; off by default, since the
    # whole box within the depth band measured better with the shipped label head (README)
    label_mask: bool = False
    band: float = 2.0  # points farther than this many half extents from the median depth are dropped
    box_fraction: float = 1.0  # without a usable mask: the central part of the box used (a fraction of its sides)
    ray: str = "points"  # the centre's viewing ray: through the depth points' median ("points") or the network's
    max_points: int = 600  # observed points kept for ICP (evenly subsampled)
    icp: str = "point_to_point"  # or "none": the depth-measured translation only
    icp_rotation: bool = True  # ICP may turn the object too (False: translation only)
    icp_iterations: int = 12
    tie: float = 0.05  # fits this close (relative) to the best residual are ties: the network's rotation decides
    restarts: int = 24  # rotations spread over SO(3) that ICP also starts from: all of them for a new track,
    restarts_per_frame: int = 4  # then this many per frame in turn, beside the track's last refined rotation
    # ICP time bound per object (None: none; a frame's objects share one bound of this times their
    # number, since they are refined together). A bound makes results depend on the machine's speed,
    # so offline tools leave it off and pose_node sets it (its icp_max_ms parameter)
    max_ms: float | None = None
    inlier_m: float = 0.01  # correspondences farther than this are dropped once ICP has settled

    def __post_init__(self) -> None:
        if self.ray not in ("points", "network"):
            raise ValueError(f"ray must be points or network, got {self.ray!r}")
        if self.icp not in ("point_to_point", "none"):
            raise ValueError(f"icp must be point_to_point or none, got {self.icp!r}")


@dataclass(frozen=True)
class FusionConfig:
    """The world-frame fusion of a static object's track (``fusion``)."""

    gate_chi2: float = 16.27  # squared Mahalanobis distance over 3 dof: 99.9 % of inliers pass
    max_outliers: int = 3  # this many gated translations in a row: the object moved, the track restarts
    #: a depth-refined rotation further than this from the fused one is not fused (another mode of
    #: ICP: a flipped fit); ``max_outliers`` such in a row re-start the rotation from the newest
    rotation_gate_deg: float = 30.0
    process_translation_m: float = 0.002  # random walk per frame allowed to a "static" object
    process_rotation_rad: float = 0.01


@dataclass(frozen=True)
class UncertaintyModel:
    """Standard deviations of one frame's estimate, by where its translation came from. A network's
    translation error lies mostly along the viewing ray (Tz), so the covariance is that of a
    cylinder about the ray: ``along`` on the ray, ``lateral`` across it."""

    # sigma of Tz from the network, as a fraction of Tz: 0.3 for the model with the Tz prior, whose
    # estimates are correlated from frame to frame (chosen on validation, docs/results/stage_ak/)
    rgb_depth_fraction: float = 0.3
    rgb_lateral_px: float = 3.0  # sigma of the object's centre from the network, input-image pixels
    rgb_rotation_rad: float = 0.6
    depth_along_m: float = 0.008  # measured in the depth image (and ICP)
    depth_lateral_m: float = 0.004
    depth_rotation_rad: float = 0.4
