"""``auto`` picks the backend and precision measured fastest for the CPU's instruction sets, keeps
an explicit choice as it is, and says why; the CLI reports what it picked."""

from __future__ import annotations

from pathlib import Path

import pytest

from videopose_ros.backends import choice
from videopose_ros.backends.choice import choose_backend
from videopose_ros.cli import main
from videopose_ros.machine import cpu_description

AMX = ("avx2", "avx512f", "avx512_vnni", "avx512_bf16", "amx_bf16", "amx_int8")
AVX512_BF16 = ("avx2", "avx512f", "avx512_bf16")
NO_BF16 = ("avx2", "avx512f")


@pytest.mark.parametrize("flags", [AMX, AVX512_BF16])
def test_auto_runs_openvino_in_bf16_where_the_cpu_has_bf16_hardware(flags: tuple[str, ...]) -> None:
    picked = choose_backend("auto", "auto", cpu_flags=flags)
    assert (picked.backend, picked.precision) == ("openvino", "bfloat16")
    assert "has bf16 hardware" in picked.reason


@pytest.mark.parametrize("flags", [NO_BF16, (), ("avx2",)])
def test_auto_runs_onnxruntime_in_float32_where_bf16_would_be_emulated(flags: tuple[str, ...]) -> None:
    picked = choose_backend("auto", "auto", cpu_flags=flags)
    assert (picked.backend, picked.precision) == ("onnxruntime", "float32")
    assert "no bf16 hardware" in picked.reason


def test_an_explicit_choice_is_kept_whatever_the_cpu() -> None:
    for flags in (AMX, NO_BF16):
        assert choose_backend("torch", "bfloat16", cpu_flags=flags) == choice.BackendChoice(
            "torch", "bfloat16", "as configured")
        assert choose_backend("openvino", "float32", cpu_flags=flags).precision == "float32"


def test_auto_precision_for_a_given_backend() -> None:
    assert choose_backend("openvino", "auto", cpu_flags=AMX).precision == "bfloat16"
    assert choose_backend("openvino", "auto", cpu_flags=NO_BF16).precision == "float32"
    assert choose_backend("torch", "auto", cpu_flags=AMX).precision == "float32"  # the reference stays float32
    assert choose_backend("onnxruntime", "auto", cpu_flags=AMX).precision == "float32"


def test_auto_backend_for_a_given_precision() -> None:
    assert choose_backend("auto", "float32", cpu_flags=AMX).backend == "onnxruntime"
    assert choose_backend("auto", "bfloat16", cpu_flags=NO_BF16).backend == "openvino"
    assert choose_backend("auto", "int8", cpu_flags=NO_BF16).backend == "openvino"


def test_a_gpu_or_a_missing_runtime_falls_back_to_torch(monkeypatch: pytest.MonkeyPatch) -> None:
    picked = choose_backend("auto", "auto", device="cuda", cpu_flags=AMX)
    assert (picked.backend, picked.precision, picked.reason) == ("torch", "float32", "device cuda")
    monkeypatch.setattr(choice, "_installed", lambda module: module != "onnxruntime")
    picked = choose_backend("auto", "auto", cpu_flags=NO_BF16)
    assert (picked.backend, picked.precision) == ("torch", "float32")
    assert picked.reason == "onnxruntime is not installed"


def test_unknown_names_are_refused() -> None:
    with pytest.raises(ValueError, match="backend must be one of auto, torch, onnxruntime, openvino"):
        choose_backend("tensorrt", "auto")
    with pytest.raises(ValueError, match="precision must be one of auto, float32, bfloat16, int8"):
        choose_backend("auto", "fp8")


def test_the_cli_says_what_auto_picked(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    flags = set(Path("/proc/cpuinfo").read_text().split()) if Path("/proc/cpuinfo").is_file() else set()
    expected = "openvino in bfloat16" if flags & {"amx_bf16", "avx512_bf16"} else "onnxruntime in float32"
    with pytest.raises(SystemExit) as exited:  # no dataset there: the choice is said before eval fails
        main(["eval", "--data", str(tmp_path / "missing"), "--backend", "auto"])
    assert exited.value.code == 2
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith(f"videopose eval: {expected} (the CPU has ")
    assert err[1].startswith("videopose eval: error:")


def test_bf16_hardware_is_read_from_the_cpu_flags() -> None:
    assert choice.has_bf16_hardware(AMX) and choice.has_bf16_hardware(AVX512_BF16)
    assert not choice.has_bf16_hardware(NO_BF16) and not choice.has_bf16_hardware(())
    this_cpu = cpu_description()["cpu_flags"]
    assert choice.has_bf16_hardware() == ("avx512_bf16" in this_cpu or "amx_bf16" in this_cpu)
