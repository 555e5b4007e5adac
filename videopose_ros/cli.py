"""The ``videopose`` command line: one sub-command per tool, errors as one line and a non-zero exit."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from bags.reader import BagError
from videopose_ros.backends.choice import AUTO, BACKEND_CHOICES, PRECISION_CHOICES, choose_backend
from videopose_ros.data.ycb_video import DatasetError
from videopose_ros.errors import CheckpointError
from videopose_ros.inference.frames import DEFAULT_ROI_GROWTH, FUSION_MODES


def _synth(args: argparse.Namespace) -> None:
    from videopose_ros.data.synthetic import SynthConfig, generate_dataset

    config = SynthConfig(
        sequences=args.sequences, frames=args.frames, seed=args.seed, width=args.width, height=args.height,
        min_objects=args.objects[0], max_objects=args.objects[1], noise_sigma=args.noise / 255.0,
        moving_object=args.moving_object, occluders=args.occluders, motion_blur=args.motion_blur,
        exposure_changes=args.exposure_changes,
    )
    summary = generate_dataset(args.out, config, progress=not args.quiet, workers=args.workers)
    print(summary.format())


def _merge(args: argparse.Namespace) -> None:
    from videopose_ros.data.merge import merge_datasets

    merged = merge_datasets(args.out, args.sources)
    print(f"wrote {args.out}: " + ", ".join(f"{name} {n} frames" for name, n in merged.counts.items()))
    if merged.left_out:
        print(f"left out image sets that not every source has: {', '.join(merged.left_out)}")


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
    if args.backends is not None:
        _bench_backends(args)
        return
    if args.node or args.convert:
        import json

        from bags.bench import bench_convert, bench_node

        report = ({"node": bench_node(args.node, args.checkpoint, boxes=args.boxes, rate=args.rate,
                                      backend=args.backend, precision=args.precision, use_depth=args.depth,
                                      fusion=args.fusion, threads=args.threads)} if args.node else
                  {"convert": bench_convert(args.convert, repeats=args.repeats)})
        text = json.dumps(report, indent=2)
        print(text)
        if args.out:
            Path(args.out).write_text(text + "\n")
        return
    from videopose_ros.bench import run_bench

    run_bench(args)


def _bench_backends(args: argparse.Namespace) -> None:
    import json

    from videopose_ros.bench_backends import DEFAULT_SPECS, BackendSpec, backends_table, bench_backends

    specs = [BackendSpec.parse(text) for text in (args.backends or DEFAULT_SPECS)]
    report = bench_backends(specs, args.configs, args.objects, args.repeats, args.warmup, args.threads)
    text = json.dumps({"backends": report}, indent=2)
    if args.out:
        Path(args.out).write_text(text + "\n")
    print(text if args.json else backends_table(report))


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
    from videopose_ros.trainer import LAST

    train(config, args.out, resume=args.resume, device=args.device, progress=not args.quiet)
    if int(os.environ.get("RANK", "0")) == 0:  # under torchrun, rank 0 speaks for all
        print(f"wrote {Path(args.out) / LAST}")


def _error_line(report: dict) -> str:
    """The median errors of a report in one line."""
    parts = []
    if "rotation_median_deg" in report:
        parts.append(f"rotation {report['rotation_median_deg']:.1f} deg (asymmetric classes, "
                     f"{report['rotation_under_30deg_percent']:.0f} % under 30)")
    if "translation_median_cm" in report:
        parts.append(f"translation {report['translation_median_cm']:.2f} cm (Tz {report['tz_median_cm']:.2f} cm)")
    return "median errors: " + ", ".join(parts) if parts else "median errors: no matched object"


def _add_stage_arguments(parser: argparse.ArgumentParser, fusion: str = "none", table: bool = True) -> None:
    """--depth and --fusion: the engine's stages after the network, as pose_node's parameters; with
    ``table`` (the scoring commands) also --all-classes and --roi-growth."""
    parser.add_argument("--depth", action="store_true",
                        help="measure each translation in the depth image and refine with ICP (pose_node's use_depth)")
    parser.add_argument("--fusion", choices=FUSION_MODES, default=fusion,
                        help="static: fuse each track in the world frame with the camera poses (pose_node's default); "
                        f"none: each frame alone, as the paper scores it (default {fusion})")
    if table:
        parser.add_argument("--all-classes", action="store_true", help="print a row for every class, seen or not")
        parser.add_argument("--roi-growth", type=float, default=DEFAULT_ROI_GROWTH, metavar="SHARE",
                            help="share of each box's width and height added before the network, which was trained "
                            f"on loose boxes (pose_node's roi_growth; default {DEFAULT_ROI_GROWTH})")


def _eval(args: argparse.Namespace) -> None:
    import json

    from videopose_ros.backends import open_backend
    from videopose_ros.evaluate import ages_markdown, evaluate_dataset, evaluate_positions, positions_markdown
    from videopose_ros.weights import default_checkpoint

    checkpoint = args.checkpoint or default_checkpoint()
    model, classes = open_backend(checkpoint, args.backend, args.device, args.precision, args.threads)
    result = evaluate_dataset(model, classes, args.data, split=args.split, boxes=args.boxes, device=args.device,
                              progress=not args.quiet, use_depth=args.depth, fusion=args.fusion,
                              roi_growth=args.roi_growth, age_edges=args.by_age or ())
    report = result.to_dict()
    report.update(checkpoint=str(checkpoint), backend=args.backend, precision=args.precision, depth=args.depth,
                  fusion=args.fusion, roi_growth=args.roi_growth)
    print(result.table.to_markdown(all_classes=args.all_classes))
    print(_error_line(report))
    extra = f"label mIoU {report['label_mIoU']:.1f} %"
    if "proposal_recall@0.5" in report:
        extra += f", proposal recall at IoU 0.5 {report['proposal_recall@0.5']:.1f} %"
    print(f"{extra}; {result.frames_run} frames at {report['frames_per_s']:.1f} frames/s")
    if "by_age" in report:
        print("by the frame's index in its sequence (ALL):")
        print(ages_markdown(report["by_age"]))
    if args.positions:
        by_position = evaluate_positions(model, classes, args.data, args.positions, split=args.split,
                                         boxes=args.boxes, device=args.device, max_keyframes=args.max_keyframes,
                                         progress=not args.quiet, roi_growth=args.roi_growth)
        report["positions"] = {str(p): row for p, row in by_position.items()}
        print("key-frame position in a 20-frame clip (ALL):")
        print(positions_markdown(by_position))
    for path, text in ((args.json, json.dumps(report, indent=2)), (args.markdown, result.table.to_markdown())):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            Path(path).write_text(text)
    if args.plots:
        from videopose_ros.plots import plot_accuracy_curves

        for path in plot_accuracy_curves({Path(checkpoint).stem: result.table}, args.plots):
            print(f"wrote {path}")


def _plot_log(args: argparse.Namespace) -> None:
    from videopose_ros.plots import plot_training_log

    for log in args.logs:
        if not Path(log).is_file():
            raise ValueError(f"{log}: no such log file")
    if args.offsets and len(args.offsets) != len(args.logs):
        raise ValueError(f"--offsets needs one value per log ({len(args.logs)})")
    plot_training_log(args.logs, args.out, labels=args.labels, window=args.window, offsets=args.offsets)
    print(f"wrote {args.out}")


def _strip(args: argparse.Namespace) -> None:
    from videopose_ros.model.checkpoint import load_checkpoint, save_checkpoint

    model, classes, extra = load_checkpoint(args.checkpoint)
    save_checkpoint(args.out, model, classes, half=args.half, **extra)
    print(f"wrote {args.out} ({Path(args.out).stat().st_size / 1e6:.1f} MB{', float16' if args.half else ''})")


def _average(args: argparse.Namespace) -> None:
    from videopose_ros.model.averaging import average_checkpoints
    from videopose_ros.model.checkpoint import save_checkpoint

    model, classes = average_checkpoints(args.checkpoints)
    save_checkpoint(args.out, model, classes, half=args.half, averaged_checkpoints=len(args.checkpoints))
    print(f"wrote {args.out}: the mean of {len(args.checkpoints)} checkpoints "
          f"({Path(args.out).stat().st_size / 1e6:.1f} MB{', float16' if args.half else ''})")


def _convert(args: argparse.Namespace) -> None:
    from bags.convert import convert_dataset

    report = convert_dataset(args.root, args.out, sequences=args.sequences, split=args.split, step=args.step,
                             rate_hz=args.rate, jobs=args.jobs, compression=args.compression,
                             show_progress=not args.quiet)
    for path in report.written:
        print(f"wrote {path}")
    rate = report.frames / report.seconds if report.seconds else 0.0
    print(f"{report.frames} frames in {report.seconds:.1f} s ({rate:.1f} frames/s)")
    if report.failed:
        for sequence, error in report.failed.items():
            print(f"videopose convert: error: sequence {sequence}: {error}", file=sys.stderr)
        sys.exit(2)


def _replay(args: argparse.Namespace) -> None:
    import json

    from bags.replay import models_root, regressions, replay, report_markdown
    from videopose_ros.backends import model_classes
    from videopose_ros.data.ycb_video import load_model_points
    from videopose_ros.inference.engine import PoseEstimator
    from videopose_ros.inference.frames import EngineConfig

    if args.live:
        report = _replay_live(args)
    else:
        root = models_root(args.bags, args.models)
        points = {name: load_model_points(root, name) for name in model_classes(args.checkpoint)}
        engine = PoseEstimator.from_checkpoint(args.checkpoint, device=args.device,
                                               config=EngineConfig(use_depth=args.depth, fusion=args.fusion,
                                                                   roi_growth=args.roi_growth),
                                               backend=args.backend, precision=args.precision, threads=args.threads,
                                               model_points=points)
        report = replay(args.bags, engine, boxes=args.boxes, models=args.models, progress=not args.quiet)
    report.update(depth=args.depth, fusion=args.fusion, roi_growth=args.roi_growth)
    print(report_markdown(report, all_classes=args.all_classes))
    print(_error_line(report))
    if args.live:
        node = report["node"]
        print(f"{report['frames_run']} frames, {report['frames_without_output']} without output (skipped by the "
              f"node: {node.get('skipped', '?')}); node latency median {node.get('latency_median_ms', '?')} ms")
    else:
        print(f"{report['frames_run']} frames at {report['frames_per_s']:.1f} frames/s; the engine took "
              f"{100 * report['engine_share']:.0f} % of the time ({report['engine_frames_per_s']:.1f} frames/s alone)")
    if args.report:
        Path(args.report).parent.mkdir(parents=True, exist_ok=True)
        Path(args.report).write_text(json.dumps(report, indent=2))
    if args.baseline:
        baseline = json.loads(Path(args.baseline).read_text())
        found = regressions(report, baseline, args.tolerance)
        if found:
            for line in found:
                print(f"regression: {line}", file=sys.stderr)
            sys.exit(1)
        print(f"no AUC fell by more than {args.tolerance} against {args.baseline}")


def _play(args: argparse.Namespace) -> None:
    import rclpy

    from bags.player import play

    rclpy.init()
    node = rclpy.create_node("videopose_player")
    try:
        sent = play(args.bag, node, rate=args.rate, loop=args.loop, clock=args.clock, topics=args.topics,
                    preload=args.preload)
        print(f"published {sent} messages")
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def _replay_live(args: argparse.Namespace) -> dict:
    from bags.live import run_live, score_live, write_recording
    from videopose_ros.backends import model_classes

    if len(args.bags) != 1:
        raise ValueError("--live takes one bag")
    classes = model_classes(args.checkpoint)
    log = Path(args.node_log)
    run = run_live(args.bags[0], args.checkpoint, boxes=args.boxes, rate=args.rate, record=bool(args.record), log=log,
                   lockstep=args.lockstep,
                   parameters={"backend": args.backend, "precision": args.precision, "threads": args.threads or 0,
                               "use_depth": args.depth, "fusion": args.fusion,
                               "roi_growth": args.roi_growth})
    report = score_live(args.bags[0], run, classes, args.models)
    if args.record:
        recording = write_recording(args.record, run)
        print(f"wrote {recording}")
        if args.gif:
            from bags.animate import write_gif

            print(f"wrote {write_gif(args.bags[0], recording, args.gif)}")
    return report


def _export(args: argparse.Namespace) -> None:
    from videopose_ros.backends.onnx_export import export_onnx
    from videopose_ros.model.checkpoint import load_checkpoint

    model, classes, _ = load_checkpoint(args.checkpoint)
    exported = export_onnx(model, classes, args.out, opset=args.opset,
                           source={"checkpoint": str(args.checkpoint or "shipped")})
    for name in ("dense", "objects"):
        path = exported.graph(name)
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, onnx.checker passed)")
    print(f"wrote {exported.folder / 'manifest.json'}")


def _choose_backend(args: argparse.Namespace) -> None:
    """``auto`` in --backend / --precision replaced by this machine's choice, so that reports and
    the node name what ran; said on stderr where it was a choice (--backend auto, or a precision
    other than float32), not for the plain default of a named backend."""
    choice = choose_backend(args.backend, args.precision, getattr(args, "device", "cpu"))
    if args.backend == AUTO or (args.precision == AUTO and choice.precision != "float32"):
        print(f"videopose {args.command}: {choice.backend} in {choice.precision} ({choice.reason})", file=sys.stderr)
    args.backend, args.precision = choice.backend, choice.precision


def _add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", choices=BACKEND_CHOICES, default="torch",
                        help="inference backend (default torch, the reference; auto: the fastest here, as pose_node "
                        "picks it; the ONNX ones export on first use into the cache, or take an export folder as "
                        "--checkpoint)")
    parser.add_argument("--precision", choices=PRECISION_CHOICES, default=AUTO,
                        help="float32, bfloat16 (torch autocast, OpenVINO's bf16 hint) or int8 (ONNX backends); "
                        "default auto: bfloat16 on openvino with bf16 hardware, else float32")
    parser.add_argument("--threads", type=_positive, default=None,
                        help="inference threads (default: the cores this process may use)")


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="videopose", description="VideoPose tools: data, training, evaluation.")
    sub = parser.add_subparsers(dest="command", required=True)

    synth = sub.add_parser("synth", help="write a synthetic dataset in YCB-Video's layout")
    synth.add_argument("out", help="output dataset root: a new or empty folder")
    synth.add_argument("--sequences", type=_positive, default=2, help="number of sequences (default 2)")
    synth.add_argument("--frames", type=_positive, default=60, help="frames per sequence (default 60)")
    synth.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same data")
    synth.add_argument("--width", type=_positive, default=640, help="image width (default 640)")
    synth.add_argument("--height", type=_positive, default=480, help="image height (default 480)")
    synth.add_argument("--workers", type=_positive, default=None, help="processes (default: one per core)")
    synth.add_argument("--moving-object", action="store_true",
                       help="push one object of each sequence across the table (from a third to half of the "
                       "sequence), then leave it still: for testing the fusion's gating")
    synth.add_argument("--objects", type=_positive, nargs=2, default=(3, 8), metavar=("MIN", "MAX"),
                       help="objects placed per scene, drawn between MIN and MAX (default 3 8)")
    synth.add_argument("--noise", type=float, default=2.0,
                       help="sensor noise, standard deviation in 8-bit grey levels (default 2)")
    synth.add_argument("--occluders", action="store_true",
                       help="an arm passes in front of the objects once or twice a sequence")
    synth.add_argument("--motion-blur", action="store_true",
                       help="blur the colour along the camera's image motion (depth and labels stay sharp)")
    synth.add_argument("--exposure-changes", action="store_true",
                       help="sudden exposure jumps (x0.55-1.6) that recover over about 10 frames")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(run=_synth)

    merge = sub.add_parser("merge", help="join datasets (same classes and models) into one, linking their sequences")
    merge.add_argument("out", help="output dataset root (must not exist)")
    merge.add_argument("sources", nargs="+", help="dataset roots, at least two; sequences renumbered in this order")
    merge.set_defaults(run=_merge)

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

    evaluate = sub.add_parser(
        "eval", help="run a split as video and print the per-object ADD / ADD-S AUC table",
        description="Stream every sequence of the split through the model (memory carried and warped with "
        "the camera poses) and score the split's frames as the YCB-Video toolbox does.")
    evaluate.add_argument("--data", required=True, help="dataset root (YCB-Video layout)")
    evaluate.add_argument("--checkpoint", help="model checkpoint (default: the shipped temporal model)")
    evaluate.add_argument("--split", default="keyframe", help="image set to score: keyframe, val or a NAME "
                          "of image_sets/NAME.txt (default keyframe)")
    evaluate.add_argument("--boxes", choices=["gt", "predicted"], default="gt",
                          help="ROIs from box.txt (gt) or from the label head (predicted); default gt")
    evaluate.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    _add_backend_arguments(evaluate)
    evaluate.add_argument("--json", help="write the table (and extras) as JSON")
    evaluate.add_argument("--markdown", help="write the table as Markdown")
    evaluate.add_argument("--plots", help="folder for the accuracy-threshold curves")
    evaluate.add_argument("--positions", nargs="*", type=_positive,
                          help="also run the key-frame-position ablation (e.g. 2 5 10 15 19) on 20-frame clips")
    evaluate.add_argument("--max-keyframes", type=_positive, default=None,
                          help="key frames used by --positions (evenly spread; default all)")
    evaluate.add_argument("--by-age", nargs="+", type=_positive, metavar="INDEX",
                          help="also score by the frame's index in its sequence, the history its memory has, in "
                          "bins ending at these indices (15 35: frames 1-15, 16-35, 36 on)")
    _add_stage_arguments(evaluate)
    evaluate.add_argument("--quiet", action="store_true", help="no progress bar")
    evaluate.set_defaults(run=_eval)

    export = sub.add_parser(
        "export", help="export a checkpoint as ONNX graphs (dense part, per-object part) with a manifest",
        description="Write dense.onnx (encoder and decoders at the model's input size), objects.onnx (ROI Align, "
        "memory warp, temporal block and heads for a dynamic number of objects, memory in and out) and "
        "manifest.json. The folder runs with --backend onnxruntime or openvino.")
    export.add_argument("--checkpoint", help="model checkpoint (default: the shipped temporal model)")
    export.add_argument("--out", required=True, help="output folder")
    export.add_argument("--format", choices=["onnx"], default="onnx", help="export format (onnx)")
    export.add_argument("--opset", type=_positive, default=18, help="ONNX opset (default 18; GridSample needs 16+)")
    export.set_defaults(run=_export)

    plot_log = sub.add_parser("plot-log", help="plot the loss terms and validation AUCs of training logs")
    plot_log.add_argument("logs", nargs="+", help="log.jsonl files of one or more runs")
    plot_log.add_argument("--out", default="curves.png", help="output PNG (default curves.png)")
    plot_log.add_argument("--labels", nargs="*", help="a name per log (default: the run folder names)")
    plot_log.add_argument("--window", type=_positive, default=25, help="moving-average steps (default 25)")
    plot_log.add_argument("--offsets", nargs="*", type=int, help="steps added to each log's steps (warm starts)")
    plot_log.set_defaults(run=_plot_log)

    strip = sub.add_parser("strip", help="write a model-only checkpoint (no optimiser state), e.g. to ship it")
    strip.add_argument("checkpoint", help="model or training checkpoint")
    strip.add_argument("out", help="output checkpoint")
    strip.add_argument("--half", action="store_true", help="store the weights as float16 (half the size)")
    strip.set_defaults(run=_strip)
    average = sub.add_parser("average", help="write the uniform average of checkpoints of one model (weight "
                                             "averaging over training stages' ends)")
    average.add_argument("out", help="output model checkpoint")
    average.add_argument("checkpoints", nargs="+", help="model or training checkpoints of one config and classes")
    average.add_argument("--half", action="store_true", help="store the weights as float16 (half the size)")
    average.set_defaults(run=_average)

    convert = sub.add_parser("convert", help="YCB-Video (or synthetic) sequences -> one MCAP rosbag2 bag each")
    convert.add_argument("root", help="dataset root (YCB-Video layout)")
    convert.add_argument("out", help="output folder (one bag folder per sequence)")
    convert.add_argument("--sequences", nargs="*", help="sequence folders, e.g. 0048 0049 (default: all)")
    convert.add_argument("--split", help="convert the sequences of this image set instead")
    convert.add_argument("--step", type=_positive, default=1, help="keep every K-th frame (default 1)")
    convert.add_argument("--rate", type=float, default=30.0, help="recording rate for the stamps, Hz (default 30)")
    convert.add_argument("--jobs", type=_positive, default=1, help="sequences converted in parallel (default 1)")
    convert.add_argument("--compression", choices=["zstd", "none"], default="zstd",
                         help="MCAP chunk compression (default zstd)")
    convert.add_argument("--quiet", action="store_true", help="no progress bar")
    convert.set_defaults(run=_convert)

    replay = sub.add_parser("replay", help="run bags through the engine offline and print the per-object table",
                            description="Replay bags (folders or .mcap files) through the engine, score against "
                            "their ground truth; with --baseline, exit 1 when an AUC fell by more than --tolerance.")
    replay.add_argument("bags", nargs="+", help="bag folders or .mcap files (several give one combined table)")
    replay.add_argument("--checkpoint", help="model checkpoint (default: the shipped temporal model)")
    replay.add_argument("--boxes", choices=["gt", "predicted"], default="gt",
                        help="ROIs from /ground_truth/boxes (gt) or from the label head (predicted)")
    replay.add_argument("--models", help="dataset root with models/<class>/points.xyz (default: the one the "
                        "bag was converted from)")
    replay.add_argument("--report", help="write the report as JSON")
    replay.add_argument("--baseline", help="a report to compare with")
    replay.add_argument("--tolerance", type=float, default=1.0, help="AUC points an entry may fall (default 1)")
    replay.add_argument("--device", default="cpu", help="cpu or cuda (default cpu)")
    _add_backend_arguments(replay)
    _add_stage_arguments(replay)
    replay.add_argument("--quiet", action="store_true", help="no progress bar")
    replay.add_argument("--live", action="store_true", help="play the bag over DDS into a pose_node process instead")
    replay.add_argument("--rate", type=float, default=1.0, help="--live playback speed factor (default 1)")
    replay.add_argument("--lockstep", action="store_true",
                        help="--live: play each image only once the node answered the one before, so that a "
                             "slow machine gives the offline replay's result, not skipped frames")
    replay.add_argument("--record", help="--live: write inputs and node outputs to this MCAP bag (Foxglove)")
    replay.add_argument("--gif", help="--live --record: also draw the run (estimates and ground truth) as a GIF")
    replay.add_argument("--node-log", default=os.devnull, help="--live: file for the node's log")
    replay.set_defaults(run=_replay)

    play = sub.add_parser("play", help="publish a bag over DDS with its recorded timing (like ros2 bag play)")
    play.add_argument("bag", help="bag folder or .mcap file")
    play.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1)")
    play.add_argument("--loop", action="store_true", help="start over at the end (stamps jump back)")
    play.add_argument("--clock", action="store_true", help="publish /clock with the bag time (for use_sim_time)")
    play.add_argument("--topics", nargs="*", help="only these topics (default: all)")
    play.add_argument("--preload", action="store_true",
                      help="read the whole bag into memory before playing, so that decompressing it does not take "
                      "CPU from the nodes it feeds (about 7 ms per 640x480 frame of a zstd bag)")
    play.set_defaults(run=_play)

    bench = sub.add_parser("bench", help="time the model's stages (median of repeated runs); --json for JSON")
    bench.add_argument("--configs", nargs="+", choices=["cpu", "cpu_object", "paper"], default=["paper", "cpu"],
                       help="model configurations to time (default: paper cpu)")
    bench.add_argument("--objects", nargs="+", type=_positive, default=[1, 5], help="objects per frame (default: 1 5)")
    bench.add_argument("--repeats", type=_positive, default=10, help="timed runs per case (default 10)")
    bench.add_argument("--warmup", type=int, default=3, help="untimed runs first (default 3)")
    bench.add_argument("--threads", type=_positive, default=None,
                       help="inference threads (default: torch's; with --backends, the cores available; "
                       "with --node, the node's threads parameter)")
    bench.add_argument("--device", default="cpu", help="torch device, e.g. cpu or cuda (default cpu)")
    bench.add_argument("--json", action="store_true", help="print JSON instead of a table")
    bench.add_argument("--out", default=None, help="also write the JSON to this file")
    bench.add_argument("--node", metavar="BAG", help="instead: pose_node end to end on BAG (played at its rate) "
                       "against its transport floor and the bare engine on the same frames (JSON)")
    bench.add_argument("--boxes", choices=("gt", "predicted"), default="gt",
                       help="--node: ROIs from the bag's ground-truth boxes sent as detections (default), or from "
                       "the label head as the node does without a detector")
    bench.add_argument("--checkpoint", help="--node: model checkpoint (default: the shipped temporal model)")
    bench.add_argument("--rate", type=float, default=1.0, help="--node: playback speed factor (default 1)")
    _add_stage_arguments(bench, fusion="static", table=False)
    bench.add_argument("--backends", nargs="*", metavar="BACKEND[:PRECISION]",
                       help="instead: the engine's whole step on 640x480 frames per backend, side by side, with "
                       "the ratio to eager torch (default: torch torch:bfloat16 onnxruntime openvino "
                       "openvino:bfloat16)")
    bench.add_argument("--backend", choices=BACKEND_CHOICES, default=AUTO,
                       help="--node: the node's inference backend (default auto, as the node's default)")
    bench.add_argument("--precision", choices=PRECISION_CHOICES, default=AUTO,
                       help="--node: the node's precision (default auto)")
    bench.add_argument("--convert", metavar="ROOT", help="instead: time converting the first sequence of ROOT to a "
                       "bag against reading its files (JSON)")
    bench.set_defaults(run=_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], None] = args.run
    try:
        if hasattr(args, "backend") and (args.command != "bench" or args.node):  # bench --node, eval, replay
            _choose_backend(args)
        run(args)
    except (DatasetError, CheckpointError, BagError, ValueError, OSError) as exc:
        print(f"videopose {args.command}: error: {exc}", file=sys.stderr)
        sys.exit(2)


if __name__ == "__main__":
    main()
