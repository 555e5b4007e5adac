"""The VideoPose network: encoder, decoders, ROI Align, warped temporal memory, pose heads.

Two entry points share every layer and the per-frame step code:
- ``forward_clip`` for training: a clip of T frames with the same N objects in each;
- ``step`` for streaming: one frame and the previous ``TemporalState``, returns the new state.
Running ``step`` frame by frame over a clip gives what ``forward_clip`` gives (up to float
rounding), which the tests check.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass, fields

import torch
from torch import nn
from torch.nn import functional as F

from videopose_ros.model.config import ModelConfig
from videopose_ros.model.decoders import DECODER_STRIDE, DepthDecoder, FeatureFusion, LabelDecoder, upsample_to
from videopose_ros.model.encoder import VGG16Encoder
from videopose_ros.model.heads import PoseHeads, PoseOutput, roi_reference_depth
from videopose_ros.model.object_branch import ObjectBranch
from videopose_ros.model.roi_align import roi_align
from videopose_ros.model.temporal import TEMPORAL_BLOCKS
from videopose_ros.model.tz_prior import prior_depth
from videopose_ros.model.warp import warp_memory

ENCODER_STRIDE = 16  # conv5_3


@dataclass
class Rois:
    """Objects of a batch of frames: boxes, the image each belongs to, class.

    Boxes are in the pixel coordinates of K on the model input (pixel (u, v) has its centre at
    integer u, v), so a box that covers pixels x1..x2 is [x1 - 0.5, x2 + 0.5].
    """

    boxes: torch.Tensor  # (R, 4) x1 y1 x2 y2
    batch_index: torch.Tensor  # (R,) long
    class_ids: torch.Tensor  # (R,) long, 1-based


@dataclass
class TemporalState:
    """Memory of each ROI after a step, with what is needed to warp it into the next frame."""

    memory: torch.Tensor | None  # (R, M, P, P), None for the single-frame model
    boxes: torch.Tensor  # (R, 4) the boxes the memory was pooled over
    camera_pose: torch.Tensor  # (R, 4, 4) world->camera of that frame
    translation: torch.Tensor | None = None  # (R, 3) the estimates of that frame (zeros: none), for tz_prior
    estimates: torch.Tensor | None = None  # (R,) how many estimates each track has made so far, for tz_prior_age


@dataclass
class FrameMaps:
    """Dense outputs for a batch of frames."""

    depth: torch.Tensor  # (B, 1, H, W) metres, at input size
    label_logits: torch.Tensor  # (B, num_classes + 1, H, W)
    conv5: torch.Tensor  # (B, C5, H/16, W/16)
    depth_features: torch.Tensor  # (B, D, H/8, W/8) penultimate depth-decoder layer
    depth_coarse: torch.Tensor  # (B, 1, H/8, W/8)
    image: torch.Tensor | None = None  # (B, 3, H, W) the input, which the object branch crops


@dataclass
class StepOutput:
    pose: PoseOutput
    maps: FrameMaps
    state: TemporalState


@dataclass
class ClipOutput:
    quaternion: torch.Tensor  # (B, T, N, 4)
    translation: torch.Tensor  # (B, T, N, 3)
    center: torch.Tensor  # (B, T, N, 2)
    depth: torch.Tensor | None  # (B, T, 1, H, W); None in the object-branch stage
    label_logits: torch.Tensor | None  # (B, T, C + 1, H, W); None in the object-branch stage
    own_tz: torch.Tensor  # (B, T, N) each frame's Tz before the prior's blend (tz_prior; else the Tz)


def shallow_fields(record: object) -> tuple:
    """The fields of a dataclass instance in order, without copying (``dataclasses.astuple``
    deep-copies)."""
    return tuple(getattr(record, f.name) for f in fields(record))


def _frame(x: torch.Tensor, B: int, T: int, t: int) -> torch.Tensor:
    """Frame t of a (B*T, ...) tensor laid out clip by clip (None stays None)."""
    return None if x is None else x.view(B, T, *x.shape[1:])[:, t]


class VideoPose(nn.Module):
    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        c1, c2, c3, c4, c5 = config.vgg_channels()
        self.encoder = VGG16Encoder((c1, c2, c3, c4, c5), norm=config.encoder_norm)
        self.fusion = FeatureFusion(c4, c5, config.embed_channels)
        self.depth_decoder = DepthDecoder(config.embed_channels, config.decoder_channels)
        self.label_decoder = LabelDecoder(config.embed_channels, config.decoder_channels, config.num_classes)
        roi_channels = c5 + config.decoder_channels
        self.object_branch = None
        if config.object_crop:
            self.object_branch = ObjectBranch(config.object_crop, config.object_channels)
            roi_channels += config.object_channels
        self.temporal = TEMPORAL_BLOCKS[config.temporal](roi_channels, config.memory_channels, config.fused_channels)
        self.heads = PoseHeads(config.fused_channels * config.roi_size**2, config.head_width, config.num_classes,
                               rotation=config.rotation, tz=config.tz, rotation_form=config.rotation_form,
                               tz_prior=config.tz_prior, tz_prior_age=config.tz_prior_age)
        self.set_encoder_frozen(config.freeze_encoder)
        #: Optional ``name -> context manager`` called around each stage (``videopose bench`` sets it).
        self.stage_timer: Callable[[str], AbstractContextManager[object]] | None = None

    def _stage(self, name: str) -> AbstractContextManager[object]:
        return nullcontext() if self.stage_timer is None else self.stage_timer(name)

    def set_encoder_frozen(self, frozen: bool) -> None:
        """Freeze the VGG-16 weights (the paper freezes PoseCNN's) or let them train; a frozen
        encoder also keeps its BatchNorm statistics (it stays in eval mode)."""
        self.encoder_frozen = frozen
        for parameter in self.encoder.parameters():
            parameter.requires_grad_(not frozen)
        self.train(self.training)

    def train(self, mode: bool = True) -> VideoPose:
        super().train(mode)
        if getattr(self, "encoder_frozen", False):
            self.encoder.eval()
        return self

    # --- shared per-frame pieces -------------------------------------------------------------

    def encode(self, images: torch.Tensor) -> FrameMaps:
        """Encoder and decoders for frames (B, 3, H, W), RGB in [0, 1], at the configured input size."""
        height, width = images.shape[-2:]
        if (height, width) != (self.config.input_height, self.config.input_width):
            raise ValueError(
                f"images are {width}x{height}, the model expects {self.config.input_width}x{self.config.input_height}"
            )
        with self._stage("encoder"):
            conv4, conv5 = self.encoder(images)
        with self._stage("decoders"):
            embedded = self.fusion(conv4, conv5)
            depth_coarse, depth_features = self.depth_decoder(embedded)
            label_coarse, _ = self.label_decoder(embedded)
            return FrameMaps(
                depth=upsample_to(depth_coarse, height, width),
                label_logits=upsample_to(label_coarse, height, width),
                conv5=conv5,
                depth_features=depth_features,
                depth_coarse=depth_coarse,
                image=images,
            )

    def pool(self, maps: FrameMaps, rois: Rois) -> tuple[torch.Tensor, torch.Tensor]:
        """ROI features (R, C5 + D, P, P) and the mean depth of each ROI cell (R, P, P)."""
        cfg = self.config
        args = dict(output_size=cfg.roi_size, sampling_ratio=cfg.sampling_ratio, aligned=True)
        edges = rois.boxes + 0.5  # roi_align's continuous coordinates put pixel centres at +0.5
        index = rois.batch_index
        from_conv5 = roi_align(maps.conv5, edges, index, spatial_scale=1 / ENCODER_STRIDE, **args)
        from_depth = roi_align(maps.depth_features, edges, index, spatial_scale=1 / DECODER_STRIDE, **args)
        cell_depth = roi_align(maps.depth_coarse.detach(), edges, index, spatial_scale=1 / DECODER_STRIDE, **args)
        parts = [from_conv5, from_depth]
        if self.object_branch is not None:
            if maps.image is None:
                raise ValueError("the object branch needs the input image in FrameMaps.image")
            with self._stage("object_branch"):
                parts.append(self.object_branch(maps.image, rois.boxes, index))
        return torch.cat(parts, dim=1), cell_depth[:, 0]

    def temporal_step(
        self,
        maps: FrameMaps,
        rois: Rois,
        K: torch.Tensor,
        camera_pose: torch.Tensor,
        state: TemporalState | None,
        roi_keep: torch.Tensor | None = None,
    ) -> tuple[PoseOutput, TemporalState]:
        """ROI Align, warp of the previous memory, temporal block and heads for one frame.

        ``K`` (B, 3, 3) and ``camera_pose`` (B, 4, 4, world->camera) are per image; ``state`` holds
        one memory row per ROI in the same order (``None``: no history, memory starts at zero).
        ``roi_keep`` (R,), 1 or 0 per ROI, multiplies its pooled features: a 0 leaves the temporal
        block only the memory to estimate that ROI from (training's feature dropout).
        """
        with self._stage("roi_align"):
            features, cell_depth = self.pool(maps, rois)
        if roi_keep is not None:
            features = features * roi_keep.to(features.dtype)[:, None, None, None]
        K_roi = K[rois.batch_index]
        pose_roi = camera_pose[rois.batch_index]
        memory = None
        if self.temporal.has_memory and state is not None and state.memory is not None:
            with self._stage("warp"):
                memory = warp_memory(
                    state.memory, state.boxes, rois.boxes, cell_depth, K_roi, state.camera_pose, pose_roi
                )
        with self._stage("temporal"):
            fused, new_memory = self.temporal(features, memory)
        prior = estimates = None
        if self.config.tz_prior:
            prior = rois.boxes.new_zeros(rois.boxes.shape[0])
            if state is not None and state.translation is not None:
                prior = prior_depth(state.translation, state.camera_pose, pose_roi)
        if self.config.tz_prior_age:
            known = state is not None and state.estimates is not None
            estimates = state.estimates.to(prior.dtype) if known else torch.zeros_like(prior)
        with self._stage("heads"):
            reference = roi_reference_depth(cell_depth) if self.config.tz == "roi_depth" else None
            pose = self.heads(fused, rois.class_ids, rois.boxes, K_roi, reference, prior, estimates)
        translation = pose.translation.detach() if self.config.tz_prior else None
        made = None if estimates is None else estimates + 1
        return pose, TemporalState(new_memory, rois.boxes, pose_roi, translation, made)

    # --- entry points ----------------------------------------------------------------------

    def step(
        self,
        images: torch.Tensor,
        K: torch.Tensor,
        camera_pose: torch.Tensor,
        rois: Rois,
        state: TemporalState | None = None,
    ) -> StepOutput:
        """One streaming step: frames (B, 3, H, W) in [0, 1], intrinsics (B, 3, 3) of the model input,
        world->camera poses (B, 4, 4), this frame's ROIs and the state the previous step returned."""
        maps = self.encode(images)
        pose, new_state = self.temporal_step(maps, rois, K, camera_pose, state)
        return StepOutput(pose, maps, new_state)

    def forward(self, *clip: torch.Tensor, roi_keep: torch.Tensor | None = None) -> ClipOutput:
        """``forward_clip``, so that wrappers such as DistributedDataParallel drive training."""
        return self.forward_clip(*clip, roi_keep=roi_keep)

    def forward_clip(
        self,
        frames: torch.Tensor,
        K: torch.Tensor,
        camera_poses: torch.Tensor,
        boxes: torch.Tensor,
        class_ids: torch.Tensor,
        depth: torch.Tensor | None = None,
        roi_keep: torch.Tensor | None = None,
    ) -> ClipOutput:
        """A clip: frames (B, T, 3, H, W), K (B, 3, 3), camera poses (B, T, 4, 4), boxes (B, T, N, 4)
        and class ids (B, N) of the N objects present in every frame. The encoder runs over all
        B*T frames at once; the temporal recursion then runs frame by frame.

        ``depth`` (B, T, H, W), metres, given: the object-branch stage of training. The encoder and
        decoders are skipped, their ROI features read zeros and the memory is warped with this depth
        (``dense_stage_maps``); ``depth`` and ``label_logits`` of the output are then None.

        ``roi_keep`` (B, T, N), 1 or 0: per object and frame, whether its pooled features reach the
        temporal block (``temporal_step``); None keeps all."""
        B, T = frames.shape[:2]
        N = class_ids.shape[1]
        if depth is None:
            maps_all = self.encode(frames.flatten(0, 1))
        else:
            maps_all = self.dense_stage_maps(frames.flatten(0, 1), depth.flatten(0, 1))
        batch_index = torch.arange(B, device=frames.device).repeat_interleave(N)
        ids = class_ids.reshape(-1)
        state: TemporalState | None = None
        outputs: list[PoseOutput] = []
        for t in range(T):
            maps_t = FrameMaps(*(_frame(x, B, T, t) for x in shallow_fields(maps_all)))
            rois = Rois(boxes[:, t].reshape(-1, 4), batch_index, ids)
            keep = None if roi_keep is None else roi_keep[:, t].reshape(-1)
            pose, state = self.temporal_step(maps_t, rois, K, camera_poses[:, t], state, keep)
            outputs.append(pose)
        dense = depth is None
        return ClipOutput(
            quaternion=torch.stack([o.quaternion.view(B, N, 4) for o in outputs], dim=1),
            translation=torch.stack([o.translation.view(B, N, 3) for o in outputs], dim=1),
            center=torch.stack([o.center.view(B, N, 2) for o in outputs], dim=1),
            depth=maps_all.depth.view(B, T, *maps_all.depth.shape[1:]) if dense else None,
            label_logits=maps_all.label_logits.view(B, T, *maps_all.label_logits.shape[1:]) if dense else None,
            own_tz=torch.stack([o.own_tz.view(B, N) for o in outputs], dim=1),
        )

    def dense_stage_maps(self, images: torch.Tensor, depth: torch.Tensor) -> FrameMaps:
        """Stand-in maps for training the object branch on its own: zero conv5 and depth-decoder
        features (so only the branch informs the heads) and the true depth, at stride 8, for the
        memory warp. The dense maps are placeholders of size one."""
        if self.object_branch is None:
            raise ValueError("training without the dense stage needs the object branch (model.object_crop > 0)")
        c5 = self.config.vgg_channels()[-1]
        n, height, width = depth.shape
        h8, w8 = height // DECODER_STRIDE, width // DECODER_STRIDE
        coarse = F.interpolate(depth[:, None].to(images.dtype), size=(h8, w8), mode="nearest")
        zeros = images.new_zeros((n, 1, 1, 1))
        return FrameMaps(
            depth=zeros, label_logits=zeros,
            conv5=images.new_zeros((n, c5, height // ENCODER_STRIDE, width // ENCODER_STRIDE)),
            depth_features=images.new_zeros((n, self.config.decoder_channels, h8, w8)),
            depth_coarse=coarse, image=images,
        )

    def dense_input_weights(self) -> list[torch.Tensor]:
        """The temporal block's first-layer weights that read the paper's pooled features (conv5 and
        depth decoder), per conv; zeroed before the object-branch stage so that a later joint stage
        starts from exactly the model that stage trained."""
        cfg = self.config
        dense_channels = cfg.vgg_channels()[-1] + cfg.decoder_channels
        roi_channels = dense_channels + (cfg.object_channels if cfg.object_crop else 0)
        readers = {roi_channels, roi_channels + cfg.memory_channels}  # [ROI features, memory] inputs
        convs = [m for m in self.temporal.modules() if isinstance(m, nn.Conv2d) and m.in_channels in readers]
        return [c.weight[:, :dense_channels] for c in convs]
