"""Soak benchmark of pose_node (not a CI test): a bag looped over DDS at its recorded rate for
``--minutes``, with the node's resident memory sampled and its outputs counted; prints JSON.

    .venv/bin/python scripts/soak.py BAG --minutes 10 [--checkpoint CKPT] [--backend B --precision P] [--out soak.json]

Every image the node received must be accounted for: published, skipped (a newer frame took its
place) or rejected; resident memory growth is measured after a one-minute warm-up.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bags.live import STARTUP_S, diagnostics_account_for, node_inputs, start_node
from bags.player import play
from videopose_ros.backends.choice import choose_backend
from videopose_ros.dds import use_large_image_transport
from videopose_ros.machine import machine_info


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


FINAL_WAIT_S = 15.0  # after playback, the longest wait for diagnostics that cover the last output


def main() -> None:
    parser = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()))
    parser.add_argument("bag", help="a converted bag (a folder with metadata.yaml)")
    parser.add_argument("--minutes", type=float, default=10.0, help="how long to play (default 10)")
    parser.add_argument("--checkpoint", default=None, help="model checkpoint (default: the shipped temporal model)")
    parser.add_argument("--backend", default="auto", help="the node's backend (auto, torch, onnxruntime, openvino)")
    parser.add_argument("--precision", default="auto", help="the node's precision (auto, float32, bfloat16, int8)")
    parser.add_argument("--out", default=None, help="also write the JSON to this file")
    args = parser.parse_args()

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from vision_msgs.msg import Detection3DArray

    log = Path(args.out or "soak").with_suffix(".node.log")
    choice = choose_backend(args.backend, args.precision)  # what the node will pick, for the report
    args.backend, args.precision = choice.backend, choice.precision
    node_proc = start_node(args.checkpoint, "gt", log, {"backend": args.backend, "precision": args.precision})
    use_large_image_transport()  # start_node gives the node the large-image DDS profile; this process plays
    rclpy.init()
    node = rclpy.create_node("videopose_soak")
    outputs = {"count": 0, "at": 0.0, "diagnostics_at": 0.0}  # outputs so far; when the last one and diagnostics came
    diagnostics: dict[str, str] = {}

    def on_output(_msg: Detection3DArray) -> None:
        outputs["count"] += 1
        outputs["at"] = time.monotonic()

    def on_diagnostics(msg: DiagnosticArray) -> None:
        values = {kv.key: kv.value for s in msg.status if "pose_node" in s.name for kv in s.values}
        if values:
            diagnostics.update(values)
            outputs["diagnostics_at"] = time.monotonic()

    node.create_subscription(Detection3DArray, "/pose_node/detections", on_output,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop, stop_playing = threading.Event(), threading.Event()  # spinning goes on after playback, for the last outputs

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    threading.Thread(target=spin, daemon=True).start()
    player = rclpy.create_node("videopose_soak_player")
    started = threading.Event()  # set at the first message played: the soak's minutes count from there
    playing = threading.Thread(target=lambda: play(args.bag, player, loop=True, stop=stop_playing,
                                                     topics=node_inputs("gt"), preload=True,
                                                     wait_for=node_inputs("gt"), wait_timeout_s=STARTUP_S,
                                                     before_publish=lambda *_: started.set()),
                               daemon=True)
    playing.start()
    while not started.wait(timeout=1.0):  # the node loads (and may first export) its model
        if node_proc.poll() is not None or not playing.is_alive():
            stop.set()
            sys.exit(f"soak: pose_node did not start; its log: {log}")
    start = time.monotonic()
    samples = []
    while time.monotonic() - start < args.minutes * 60:
        if node_proc.poll() is not None:  # a soak is for finding exactly this
            stop.set()
            stop_playing.set()
            sys.exit(f"soak: pose_node exited with code {node_proc.returncode} after "
                     f"{time.monotonic() - start:.0f} s; its log: {log}")
        samples.append((time.monotonic() - start, rss_mb(node_proc.pid)))
        time.sleep(10.0)
    stop_playing.set()
    # the last frames finish; then diagnostics sent after the last output must account for every
    # image (published, skipped or rejected), or the soak reports what they left unaccounted
    deadline = time.monotonic() + FINAL_WAIT_S
    while time.monotonic() < deadline and not (outputs["diagnostics_at"] > outputs["at"] + 0.1
                                               and diagnostics_account_for(diagnostics, outputs["count"])):
        time.sleep(0.1)
    final = dict(diagnostics)
    stop.set()
    node_proc.terminate()
    node_proc.wait(timeout=30)
    warm = [mb for t, mb in samples if t >= 60.0] or [mb for _, mb in samples]
    received, processed = int(final.get("received", 0)), int(final.get("processed", 0))
    skipped, rejected = int(final.get("skipped", 0)), int(final.get("rejected", 0))
    report = {
        "machine": machine_info(), "bag": args.bag, "minutes": args.minutes, "backend": args.backend,
        "precision": args.precision,
        "rss_mb_after_warmup": round(warm[0], 1), "rss_mb_end": round(warm[-1], 1),
        "rss_growth_mb": round(warm[-1] - warm[0], 1), "rss_max_mb": round(max(mb for _, mb in samples), 1),
        "images_received": received, "processed": processed, "skipped": skipped, "rejected": rejected,
        "outputs_received": outputs["count"], "unaccounted": received - processed - skipped - rejected,
        "output_rate_hz": round(outputs["count"] / (args.minutes * 60), 2),
        "samples": [(round(t), round(mb, 1)) for t, mb in samples],
    }
    text = json.dumps(report, indent=2)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    node.destroy_node()
    player.destroy_node()
    rclpy.shutdown()


if __name__ == "__main__":
    main()
