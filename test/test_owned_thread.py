"""start_owned_thread: the model is loaded and run on one thread, and a loading error reaches the caller."""

from __future__ import annotations

import threading

import pytest

from videopose_ros.owned_thread import start_owned_thread


def test_load_and_work_run_on_one_new_thread_and_the_result_comes_back() -> None:
    seen: dict[str, int] = {}
    done = threading.Event()

    def load() -> str:
        seen["load"] = threading.get_ident()
        return "model"

    def work() -> None:
        seen["work"] = threading.get_ident()
        done.set()

    loaded, thread = start_owned_thread(load, work, "owned-test")
    assert loaded == "model" and thread.name == "owned-test" and thread.daemon
    assert done.wait(5.0)
    thread.join(5.0)
    assert seen["load"] == seen["work"] == thread.ident != threading.get_ident()


def test_a_loading_error_is_raised_in_the_caller_and_work_never_runs() -> None:
    worked = threading.Event()

    def load() -> str:
        raise ValueError("checkpoint is for other classes")

    with pytest.raises(ValueError, match="checkpoint is for other classes"):
        start_owned_thread(load, worked.set, "owned-test")
    assert not worked.wait(0.2)


def test_the_caller_waits_for_a_slow_load() -> None:
    release = threading.Event()
    order: list[str] = []

    def load() -> int:
        release.wait(5.0)
        order.append("loaded")
        return 7

    threading.Timer(0.1, release.set).start()
    loaded, _ = start_owned_thread(load, lambda: None, "owned-test")
    order.append("returned")
    assert loaded == 7 and order == ["loaded", "returned"]
