"""The exported graphs on OpenVINO's CPU plugin, in float32 or (AMX / AVX-512 BF16) bfloat16."""

from __future__ import annotations

import numpy as np

from videopose_ros.backends.base import PRECISIONS, available_cores, check_choice
from videopose_ros.backends.exported import ExportedBackend
from videopose_ros.backends.onnx_export import ExportedModel

_HINTS = {"float32": "f32", "bfloat16": "bf16"}


class OpenVinoBackend(ExportedBackend):
    name = "openvino"

    def __init__(self, exported: ExportedModel, threads: int | None = None, precision: str = "float32") -> None:
        import openvino as ov

        super().__init__(exported)
        # the CPU plugin picks bf16 by itself on AMX machines; the precision is always stated
        self.precision = check_choice("precision", precision, PRECISIONS)
        core = ov.Core()
        properties = {"INFERENCE_NUM_THREADS": threads or available_cores(), "PERFORMANCE_HINT": "LATENCY",
                      "INFERENCE_PRECISION_HINT": _HINTS[self.precision]}
        self._requests = {}
        for graph in ("dense", "objects"):
            compiled = core.compile_model(core.read_model(str(exported.graph(graph))), "CPU", properties)
            self._requests[graph] = (compiled.create_infer_request(), [o.get_any_name() for o in compiled.outputs])

    def _run(self, graph: str, feeds: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        request, names = self._requests[graph]
        request.infer(feeds)
        # copies: the request's output buffers are overwritten by its next run
        return {name: np.array(request.get_tensor(name).data) for name in names}
