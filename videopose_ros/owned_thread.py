"""A worker thread that builds what it works with: ``start_owned_thread(load, work)`` runs
``load()`` on a new thread and then ``work()`` on that same thread, and hands the caller the
result (or ``load``'s error) once loading is done.

Why: a model should be built, warmed up and run on one thread. Eager torch on OpenMP (libgomp)
gives each thread that runs parallel code its own pool of helper threads; once more helpers exist
than cores, libgomp cuts their spinning short and every parallel section waits for sleeping
helpers. Measured on 2 cores: a step took 55 ms on a worker thread when the model had been
warmed up on the main thread, and 29 ms when it was built and warmed up on the worker itself.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def start_owned_thread(load: Callable[[], T], work: Callable[[], None], name: str) -> tuple[T, threading.Thread]:
    """Start a daemon thread ``name`` that calls ``load()`` and then ``work()``; return the
    loaded object and the thread once ``load`` has returned. If ``load`` raises, its exception is
    raised here and ``work`` never runs."""
    outcome: dict[str, object] = {}
    ready = threading.Event()

    def run() -> None:
        try:
            outcome["loaded"] = load()
        except BaseException as exc:  # handed over to the caller
            outcome["error"] = exc
            return
        finally:
            ready.set()
        work()

    thread = threading.Thread(target=run, name=name, daemon=True)
    thread.start()
    ready.wait()
    if "error" in outcome:
        raise outcome["error"]
    return outcome["loaded"], thread
