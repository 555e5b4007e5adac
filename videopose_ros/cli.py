"""The ``videopose`` command line: one sub-command per tool, errors as one line and a non-zero exit."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

from videopose_ros.data.ycb_video import DatasetError
from videopose_ros.model.checkpoint import CheckpointError


def _synth(args: argparse.Namespace) -> None:
    from videopose_ros.data.synthetic import SynthConfig, generate_dataset

    config = SynthConfig(
        sequences=args.sequences, frames=args.frames, seed=args.seed, width=args.width, height=args.height
    )
    summary = generate_dataset(args.out, config, progress=not args.quiet, workers=args.workers)
    print(summary.format())


def _preview(args: argparse.Namespace) -> None:
    from videopose_ros.data.preview import save_preview
    from videopose_ros.data.ycb_video import list_frames

    frames = list_frames(args.root, args.sequence)
    if not frames:
        raise DatasetError(f"{args.root}/data/{args.sequence}: no frames")
    picks = args.frames or [frames[0], frames[len(frames) // 2], frames[-1]]
    save_preview(args.root, [p if "/" in p else f"{args.sequence}/{int(p):06d}" for p in picks], args.out)
    print(f"wrote {args.out}")


def _bench(args: argparse.Namespace) -> None:
    from videopose_ros.bench import run_bench

    run_bench(args)


def _train(args: argparse.Namespace) -> None:
    from videopose_ros.train_config import TrainConfig, apply_overrides
    from videopose_ros.trainer import load_training_state, train

    overrides = list(args.overrides)
    if args.data:
        overrides.append(f"data.root={args.data}")
    if args.config:
        config = TrainConfig.from_yaml(args.config, overrides)
    elif args.resume:
        config = apply_overrides(TrainConfig.from_dict(load_training_state(args.resume)["training"]["config"]),
                                 overrides)
    else:
        raise ValueError("give --config CONFIG.yaml (or --resume CKPT to continue with its own config)")
    last = train(config, args.out, resume=args.resume, device=args.device, progress=not args.quiet)
    print(f"wrote {last}")


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="videopose", description="VideoPose tools: data, training, evaluation.")
    sub = parser.add_subparsers(dest="command", required=True)

    synth = sub.add_parser("synth", help="write a synthetic dataset in YCB-Video's layout")
    synth.add_argument("out", help="output dataset root")
    synth.add_argument("--sequences", type=_positive, default=2, help="number of sequences (default 2)")
    synth.add_argument("--frames", type=_positive, default=60, help="frames per sequence (default 60)")
    synth.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same data")
    synth.add_argument("--width", type=_positive, default=640, help="image width (default 640)")
    synth.add_argument("--height", type=_positive, default=480, help="image height (default 480)")
    synth.add_argument("--workers", type=_positive, default=None, help="processes (default: one per core)")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(run=_synth)

    preview = sub.add_parser("preview", help="plot frames of a sequence: colour with GT poses, depth, label")
    preview.add_argument("root", help="dataset root (YCB-Video layout)")
    preview.add_argument("--sequence", default="0000", help="sequence folder (default 0000)")
    preview.add_argument("--frames", nargs="*", help="frame numbers or ids (default: first, middle, last)")
    preview.add_argument("--out", default="preview.png", help="output PNG (default preview.png)")
    preview.set_defaults(run=_preview)

    train = sub.add_parser(
        "train", help="train VideoPose on a dataset in YCB-Video's layout (also under torchrun)",
        description="Train VideoPose. Settings come from --config and may be overridden as section.key=value "
        "(or key=value where the name is unique), e.g. schedule.max_steps=100 temporal=none.")
    train.add_argument("--config", help="training YAML (e.g. config/train_cpu.yaml)")
    train.add_argument("--data", help="dataset root (overrides data.root)")
    train.add_argument("--out", default="out/train",
                       help="folder for last.pt, log.jsonl, config.yaml (default out/train)")
    train.add_argument("--resume", help="training checkpoint to continue from exactly")
    train.add_argument("--device", default=None, help="cpu or cuda (default: cuda when available)")
    train.add_argument("--quiet", action="store_true", help="no progress bar")
    train.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    train.set_defaults(run=_train)

    bench = sub.add_parser("bench", help="time the model's stages (median of repeated runs); --json for JSON")
    bench.add_argument("--configs", nargs="+", choices=["cpu", "paper"], default=["paper", "cpu"],
                       help="model configurations to time (default: paper cpu)")
    bench.add_argument("--objects", nargs="+", type=_positive, default=[1, 5], help="objects per frame (default: 1 5)")
    bench.add_argument("--repeats", type=_positive, default=10, help="timed runs per case (default 10)")
    bench.add_argument("--warmup", type=int, default=3, help="untimed runs first (default 3)")
    bench.add_argument("--threads", type=_positive, default=None, help="torch intra-op threads (default: torch's)")
    bench.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    bench.add_argument("--out", default=None, help="also write the JSON to this file")
    bench.set_defaults(run=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], None] = args.run
    try:
        run(args)
    except (DatasetError, CheckpointError, ValueError, OSError) as exc:
        print(f"videopose {args.command}: error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
