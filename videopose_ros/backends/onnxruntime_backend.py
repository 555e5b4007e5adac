"""The exported graphs on ONNX Runtime's CPU execution provider."""

from __future__ import annotations

import numpy as np

from videopose_ros.backends.exported import ExportedBackend, unloadable
from videopose_ros.backends.names import available_cores, check_choice
from videopose_ros.backends.onnx_export import ExportedModel
from videopose_ros.backends.quantize import INT8_GRAPH


class OnnxRuntimeBackend(ExportedBackend):
    name = "onnxruntime"

    def __init__(self, exported: ExportedModel, threads: int | None = None, precision: str = "float32") -> None:
        import onnxruntime as ort

        self.precision = check_choice("onnxruntime precision", precision, ("float32", "int8"))
        super().__init__(exported, INT8_GRAPH if precision == "int8" else "dense")
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads or available_cores()
        options.inter_op_num_threads = 1
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        # idle worker threads sleep instead of spinning: in the node they share the cores with
        # the DDS and callback threads
        options.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self._sessions = {}
        for graph, file in (("dense", self.dense_graph), ("objects", "objects")):
            path = exported.graph(file)
            try:
                self._sessions[graph] = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
            except Exception as exc:  # onnxruntime raises its own pybind error types
                raise unloadable(path, self.name, exc) from exc
        self._outputs = {graph: [o.name for o in s.get_outputs()] for graph, s in self._sessions.items()}

    def wait_until_compiled(self) -> None:
        """onnxruntime compiles nothing in the background."""

    def _run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        values = self._sessions[graph].run(None, feeds)
        return dict(zip(self._outputs[graph], values, strict=True))
