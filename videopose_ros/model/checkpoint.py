"""Checkpoints as data: the model config, the class names and the state dict, loadable with
``torch.load(..., weights_only=True)`` so that opening one never runs code."""

from __future__ import annotations

import os
import pickle
from collections.abc import Sequence
from pathlib import Path

import torch

from videopose_ros.errors import CheckpointError
from videopose_ros.model.config import ModelConfig
from videopose_ros.model.videopose import VideoPose

FORMAT = "videopose-checkpoint-1"


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (torch's unpickling errors run to many lines)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else ""


def checkpoint_payload(model: VideoPose, classes: Sequence[str], half: bool = False,
                       **extra: float | int | str) -> dict:
    """The dict a checkpoint file holds; ``half`` stores floating-point weights as float16 (they
    load back into float32 parameters)."""
    if len(classes) != model.config.num_classes:
        raise ValueError(f"{len(classes)} class names for a model of {model.config.num_classes} classes")
    state = model.state_dict()
    if half:
        state = {k: v.half() if v.is_floating_point() else v for k, v in state.items()}
    return {"format": FORMAT, "config": model.config.to_dict(), "classes": list(classes), "state_dict": state,
            "extra": dict(extra)}


def atomic_save(payload: dict, path: str | Path) -> None:
    """``torch.save`` to a temporary name beside ``path``, then rename: never a half-written file."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save(payload, tmp)
    os.replace(tmp, path)


def save_checkpoint(path: str | Path, model: VideoPose, classes: Sequence[str], half: bool = False,
                    **extra: float | int | str) -> None:
    """Write ``model`` with its config and class names (plus plain-value metadata such as the epoch)."""
    atomic_save(checkpoint_payload(model, classes, half, **extra), path)


def read_payload(path: str | Path, map_location: str = "cpu") -> dict:
    """The raw dict of a videopose checkpoint file (model or training), read as data only."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such file")
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:  # torch's own text here suggests weights_only=False: not for us
        raise CheckpointError(f"{path}: not a readable checkpoint (not a torch file, or one holding code "
                              "besides data; checkpoints are read as data only)") from exc
    except Exception as exc:  # torch raises zip and runtime errors for damaged files
        reason = f"{exc.__class__.__name__}: {first_line(exc)}"
        raise CheckpointError(f"{path}: not a readable checkpoint ({reason})") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path}: not a videopose checkpoint (format {FORMAT!r} expected)")
    return payload


def load_checkpoint(
    path: str | Path | None = None, expected_classes: Sequence[str] | None = None, map_location: str = "cpu"
) -> tuple[VideoPose, list[str], dict]:
    """The model (in eval mode), its class names and the metadata; ``path`` None loads the shipped
    temporal model. With ``expected_classes``, a checkpoint trained for other classes (or another
    order) is refused."""
    if path is None:
        from videopose_ros.weights import default_checkpoint

        path = default_checkpoint()
    path = Path(path)
    payload = read_payload(path, map_location)
    classes = list(payload["classes"])
    if expected_classes is not None and classes != list(expected_classes):
        missing = sorted(set(expected_classes) - set(classes))
        raise CheckpointError(
            f"{path}: trained for other classes ({len(classes)} classes; missing {missing[:5]}"
            f"{' ...' if len(missing) > 5 else ''}{'; order differs' if not missing else ''})"
        )
    try:
        model = VideoPose(ModelConfig.from_dict(payload["config"]))
        model.load_state_dict(payload["state_dict"])
    except (TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{path}: config and weights do not fit ({exc})") from exc
    return model.eval(), classes, dict(payload.get("extra", {}))


def load_tz_prior_checkpoint(path: str | Path) -> tuple[VideoPose, list[str], dict]:
    """``load_checkpoint`` for the tools that read or change the Tz prior's gate: a model without
    the prior (``model.tz_prior`` off) is refused."""
    model, classes, extra = load_checkpoint(path)
    if model.heads.tz_gate is None:
        raise CheckpointError(f"{path}: the model has no Tz prior (model.tz_prior is off)")
    return model, classes, extra


#: The dense stage's modules (encoder, feature fusion, depth and label decoders): what a run that
#: trained only the per-pixel outputs hands to the pose models (``schedule.init_dense_from``).
DENSE_MODULES = ("encoder.", "fusion.", "depth_decoder.", "label_decoder.")
#: The Tz prior gate's weight, whose last column reads the prior's age with ``tz_prior_age``.
AGE_GATE = "heads.tz_gate.gate.weight"


def warm_start(model: VideoPose, path: str | Path, classes: Sequence[str],
               only: Sequence[str] | None = None) -> list[str]:
    """Initialise ``model`` from another checkpoint of the same classes: every tensor of equal
    name and shape is copied (``only``: just those whose names start with one of these prefixes).
    A recurrent block started from a single-frame one takes its
    feature weights, with the memory's input weights at zero and the memory's output rows left
    as initialised, so that the temporal model begins by computing exactly what the single-frame
    model computed (a two-stage schedule). A Tz prior gate that reads the prior's age, started from
    one that does not, begins with that input's weight at zero: the same shares. Heads wider than
    the source's (``model.head_width``) take its hidden units as their first ones, the new units'
    outgoing weights at zero (``_widen_head``), so they too begin by computing what the source
    computed. Returns the names left as initialised."""
    payload = read_payload(path)
    if list(payload["classes"]) != list(classes):
        raise CheckpointError(f"{path}: trained for other classes than the ones being trained")
    if only is None and payload["config"].get("tz_prior") and not model.config.tz_prior:
        raise CheckpointError(f"{path}: the model reads the track's previous depth (model.tz_prior); "
                              "the one being trained does not: set model.tz_prior=true")
    if only is None and payload["config"].get("tz_prior_age") and not model.config.tz_prior_age:
        raise CheckpointError(f"{path}: its Tz prior's gate reads the prior's age (model.tz_prior_age); "
                              "the one being trained does not: set model.tz_prior_age=true")
    source = payload["state_dict"]
    target = model.state_dict()
    memory = model.config.memory_channels
    source_width, width = payload["config"].get("head_width", model.config.head_width), model.config.head_width
    kept: list[str] = []
    with torch.no_grad():
        for name, value in target.items():
            if only is not None and not name.startswith(tuple(only)):
                continue
            given = source.get(name)
            if given is not None and given.shape == value.shape:
                value.copy_(given)
            elif name == "temporal.conv1.weight" and given is not None and given.shape[1] < value.shape[1]:
                value.zero_()
                value[:, : given.shape[1]].copy_(given)  # features in; memory in stays zero
            elif name in ("temporal.conv2.weight", "temporal.conv2.bias") and given is not None and \
                    given.shape[0] + memory == value.shape[0]:
                value[memory:].copy_(given)  # the fused rows; the memory rows keep their init
                kept.append(f"{name}[:{memory}]")
            elif name == AGE_GATE and given is not None and given.shape[1] + 1 == value.shape[1] \
                    and source_width == width:
                value.zero_()
                value[:, :-1].copy_(given)  # a gate without the age input: the age's weight starts at zero
            elif name.startswith("heads.") and given is not None and source_width < width:
                kept += _widen_head(name, value, given, source_width, width)
            else:
                kept.append(name)
    return kept


def _widen_head(name: str, value: torch.Tensor, given: torch.Tensor, source_width: int, width: int) -> list[str]:
    """Copy head tensor ``given`` (hidden width ``source_width``) into the wider ``value`` in place.

    A hidden layer keeps its units as the first ``source_width`` rows (the new rows keep their
    initialisation); a layer that reads the hidden units (an output layer, the Tz gate, whose
    inputs after the hidden units stay last) reads the old ones with the old weights and the new
    ones with zero. Returns the part left as initialised, if any."""
    rows = given.shape[0]
    if value.ndim == 1 or given.shape[1] == value.shape[1]:  # a bias, or a hidden layer's weight
        value[:rows].copy_(given)
        return [f"{name}[{rows}:]"] if rows < value.shape[0] else []
    extra_inputs = given.shape[1] - source_width  # the Tz gate's gap, |gap| (and age) after the hidden units
    value.zero_()
    value[:, :source_width].copy_(given[:, :source_width])
    value[:, width:width + extra_inputs].copy_(given[:, source_width:])
    return []

