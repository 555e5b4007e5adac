"""The exported graphs on OpenVINO's CPU plugin, in float32, (AMX / AVX-512 BF16) bfloat16, or
with the quantised INT8 dense graph (the rest in float32)."""

from __future__ import annotations

from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np

from videopose_ros.backends.exported import ExportedBackend, unloadable
from videopose_ros.backends.names import PRECISIONS, available_cores, check_choice
from videopose_ros.backends.onnx_export import ExportedModel
from videopose_ros.backends.quantize import INT8_GRAPH

_HINTS = {"float32": "f32", "bfloat16": "bf16", "int8": "f32"}
MAX_STATIC_GRAPHS = 32  # ROI counts given their own compiled graph; beyond, the dynamic one serves


class OpenVinoBackend(ExportedBackend):
    name = "openvino"

    def __init__(self, exported: ExportedModel, threads: int | None = None, precision: str = "float32") -> None:
        import openvino as ov

        # the CPU plugin picks bf16 by itself on AMX machines; the precision is always stated
        self.precision = check_choice("precision", precision, PRECISIONS)
        super().__init__(exported, INT8_GRAPH if precision == "int8" else "dense")
        core = ov.Core()
        properties = {"INFERENCE_NUM_THREADS": threads or available_cores(), "PERFORMANCE_HINT": "LATENCY",
                      "INFERENCE_PRECISION_HINT": _HINTS[self.precision]}
        self._core, self._properties = core, properties
        self._dense = self._compile(self._read(exported.graph(self.dense_graph)))
        # The per-object graph with a static ROI count runs 2 to 3 times faster on the CPU plugin
        # than with the dynamic axis, but compiling one takes about 0.3 s: the dynamic graph serves
        # a count until its static graph, compiled on a background thread (OpenVINO releases the
        # GIL there), is ready, so that a new object never stalls a stream.
        self._objects_model = self._read(exported.graph("objects"))
        self._objects_dynamic = self._compile(self._objects_model)
        self._objects_static: dict[int, Future] = {}  # ROI count -> its static graph, compiled or compiling
        self._compiler = ThreadPoolExecutor(max_workers=1, thread_name_prefix="openvino-compile")

    def _read(self, path: Path) -> object:
        try:
            return self._core.read_model(str(path))
        except Exception as exc:  # OpenVINO raises RuntimeError with its parser's text
            raise unloadable(path, self.name, exc) from exc

    def _compile(self, model: object) -> tuple[object, list[str]]:
        compiled = self._core.compile_model(model, "CPU", self._properties)
        return compiled.create_infer_request(), [o.get_any_name() for o in compiled.outputs]

    def _compile_static(self, rois: int) -> tuple[object, list[str]]:
        model = self._objects_model.clone()
        model.reshape({port.get_any_name(): [rois if d.is_dynamic else d.get_length()
                                             for d in port.get_partial_shape()] for port in model.inputs})
        return self._compile(model)

    def _objects_for(self, rois: int) -> tuple[object, list[str]]:
        """The static graph for ``rois`` objects when compiled, else the dynamic one (and the
        static one is queued)."""
        static = self._objects_static.get(rois)
        if static is None and len(self._objects_static) < MAX_STATIC_GRAPHS:
            self._objects_static[rois] = self._compiler.submit(self._compile_static, rois)
        elif static is not None and static.done():
            return static.result()
        return self._objects_dynamic

    def wait_until_compiled(self, timeout: float | None = None) -> None:
        """Block until the queued static graphs are ready (benchmarks time the steady state)."""
        for future in list(self._objects_static.values()):
            future.result(timeout)

    def _run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        request, names = self._dense if graph == "dense" else self._objects_for(len(feeds["boxes"]))
        request.infer(feeds, share_inputs=True)  # the feeds are read in place, not copied first
        # copies: the request's output buffers are overwritten by its next run
        return {name: np.array(request.get_tensor(name).data) for name in names}
