"""The exported graphs on OpenVINO's CPU plugin, in float32, (AMX / AVX-512 BF16) bfloat16, or
with the quantised INT8 dense graph (the rest in float32)."""

from __future__ import annotations

import numpy as np

from videopose_ros.backends.base import PRECISIONS, available_cores, check_choice
from videopose_ros.backends.exported import ExportedBackend
from videopose_ros.backends.onnx_export import ExportedModel
from videopose_ros.backends.quantize import INT8_GRAPH

_HINTS = {"float32": "f32", "bfloat16": "bf16", "int8": "f32"}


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
        self._dense = self._compile(core.read_model(str(exported.graph(self.dense_graph))))
        # the per-object graph is compiled for each ROI count as it comes: with static shapes the
        # CPU plugin runs it 2 to 3 times faster than with the dynamic axis (about 0.25 s per new count)
        self._objects_model = core.read_model(str(exported.graph("objects")))
        self._objects: dict[int, tuple[object, list[str]]] = {}

    def _compile(self, model: object) -> tuple[object, list[str]]:
        compiled = self._core.compile_model(model, "CPU", self._properties)
        return compiled.create_infer_request(), [o.get_any_name() for o in compiled.outputs]

    def _objects_for(self, rois: int) -> tuple[object, list[str]]:
        if rois not in self._objects:
            model = self._objects_model.clone()
            model.reshape({port.get_any_name(): [rois if d.is_dynamic else d.get_length()
                                                 for d in port.get_partial_shape()] for port in model.inputs})
            self._objects[rois] = self._compile(model)
        return self._objects[rois]

    def _run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        request, names = self._dense if graph == "dense" else self._objects_for(len(feeds["boxes"]))
        request.infer(feeds)
        # copies: the request's output buffers are overwritten by its next run
        return {name: np.array(request.get_tensor(name).data) for name in names}
