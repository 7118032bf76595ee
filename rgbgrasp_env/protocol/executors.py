"""Running independent tasks (rounds, replays) in this process, in spawned worker processes, or
as Ray actor tasks, with every result coming back to this process, which alone writes files.

A task runs on a worker: `make_worker()` (picklable: it travels to each process) builds one per
process, with `run(task, emit) -> result` and `close()`; `run` may `emit(kind, payload)` while
it goes. The handler gets, in this process, `on_event(kind, payload)` for what a task emitted,
then `on_done(task, result)` or `on_error(task, traceback)`. Events of one task always arrive
before its result (with Ray, together with it).
"""

from __future__ import annotations

import importlib.util
import multiprocessing as mp
import os
import queue
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any, Protocol

BACKENDS = ("local", "ray")


class Worker(Protocol):
    def run(self, task: Any, emit: Callable[[str, Any], None]) -> Any: ...

    def close(self) -> None: ...


class Handler(Protocol):
    def on_event(self, kind: str, payload: Any) -> None: ...

    def on_done(self, task: Any, result: Any) -> None: ...

    def on_error(self, task: Any, traceback: str) -> None: ...


def run_tasks(
    make_worker: Callable[[], Worker],
    tasks: Sequence[Any],
    handler: Handler,
    *,
    workers: int = 1,
    backend: str = "local",
) -> None:
    """Run `tasks` on workers that `make_worker` builds, reporting to `handler` in this process.

    `backend="local"`: in this process (`workers` <= 1, tasks in order) or in `workers`
    spawned processes (spawn, not fork: MuJoCo's EGL contexts and torch's threads do not
    survive a fork), each with its share of the cores. `backend="ray"`: Ray actors on the
    cluster `ray.init()` finds (`RAY_ADDRESS`, else a local instance), `workers` at a time (0:
    one per CPU of the cluster). A task that raises is reported to `on_error`; the others go on.
    ValueError for an unknown backend or a negative `workers`, before any task runs.
    """
    check_workers(workers, backend)
    if not tasks:
        return
    if backend == "ray":
        _run_ray(make_worker, tasks, handler, workers)
    elif workers <= 1:
        _run_here(make_worker, tasks, handler)
    else:
        _run_processes(make_worker, tasks, handler, workers)


def check_workers(workers: int, backend: str = "local") -> None:
    """ValueError naming the bad value unless `backend` is one of `BACKENDS` and `workers` a
    whole number >= 0 (what `run_tasks` takes: 0 and 1 run locally in this process, 0 on
    Ray is one actor per cluster CPU)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}: use one of {BACKENDS}")
    from rgbgrasp_env.protocol.config import check_whole_number

    check_whole_number("workers", workers, 0)


def share_cores(threads: int) -> None:
    """Give this process `threads` torch / OpenMP threads: workers that each took every core
    (torch's default) would oversubscribe the machine."""
    threads = max(1, threads)
    os.environ["OMP_NUM_THREADS"] = str(threads)
    if importlib.util.find_spec("torch") is not None:
        import torch

        torch.set_num_threads(threads)


def _run_here(make_worker: Callable[[], Worker], tasks: Sequence[Any], handler: Handler) -> None:
    worker = make_worker()
    try:
        for task in tasks:
            try:
                result = worker.run(task, handler.on_event)
            except Exception:
                handler.on_error(task, traceback.format_exc())
            else:
                handler.on_done(task, result)
    finally:
        worker.close()


ORPHAN_GRACE_S = 60.0
"""How long the parent waits for any word from its remaining workers once one has died from
outside: a process killed while writing to the shared event queue can leave its lock held, and
the others would block on it forever."""


def _exit_with_parent() -> None:
    """End this worker process when its parent ends, however the parent ended (a SIGTERM or
    SIGKILL skips the parent's clean-up, which would otherwise leave workers computing for
    nobody)."""
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        parent.join()  # returns once the parent process has exited
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _process_worker(make_worker: Callable[[], Worker], tasks: Any, events: Any, threads: int):
    """A worker process: run the tasks it is given, send every event to the parent."""
    _exit_with_parent()
    share_cores(threads)
    worker = make_worker()

    def emit(kind: str, payload: Any) -> None:
        events.put(("event", kind, payload))

    try:
        while (item := tasks.get()) is not None:
            index, task = item
            try:
                result = worker.run(task, emit)
                events.put(("done", index, result))
            except Exception:
                events.put(("error", index, traceback.format_exc()))
    finally:
        worker.close()
        events.put(("exit", None, None))


def _run_processes(
    make_worker: Callable[[], Worker], tasks: Sequence[Any], handler: Handler, workers: int
) -> None:
    ctx = mp.get_context("spawn")
    task_queue, events = ctx.Queue(), ctx.Queue()
    for item in enumerate(tasks):
        task_queue.put(item)
    count = min(workers, len(tasks))
    for _ in range(count):
        task_queue.put(None)
    threads = (os.cpu_count() or 1) // count
    procs = [
        ctx.Process(target=_process_worker, args=(make_worker, task_queue, events, threads))
        for _ in range(count)
    ]
    for p in procs:
        p.start()
    running, reported = count, set()
    last_event = time.monotonic()
    try:
        while running:
            try:
                kind, a, b = events.get(timeout=5.0)
            except queue.Empty:
                if not any(p.is_alive() for p in procs):
                    break
                killed = any(p.exitcode not in (None, 0) for p in procs)
                if killed and time.monotonic() - last_event > ORPHAN_GRACE_S:
                    break  # the others may be stuck on a queue lock the dead one held
                continue
            last_event = time.monotonic()
            if kind == "exit":
                running -= 1
            elif kind == "event":
                handler.on_event(a, b)
            elif kind == "done":
                reported.add(a)
                handler.on_done(tasks[a], b)
            else:
                reported.add(a)
                handler.on_error(tasks[a], b)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join()
    # A worker killed from outside (out of memory, a crash in native code) reports neither its
    # task nor the results still buffered in its queue: those tasks failed, and say so.
    codes = sorted({p.exitcode for p in procs if p.exitcode})
    for index in sorted(set(range(len(tasks))) - reported):
        handler.on_error(
            tasks[index],
            f"a worker process exited (exit codes {codes or 'none'}) before reporting this task",
        )


class _TaskActor:
    """A Ray actor: one worker, so environments and policies are built once per actor."""

    def __init__(self, make_worker: Callable[[], Worker]) -> None:
        share_cores(1)  # the actor holds one of the cluster's CPUs
        self.worker = make_worker()

    def run(self, index: int, task: Any) -> dict:
        events: list[tuple[str, Any]] = []
        try:
            result = self.worker.run(task, lambda kind, payload: events.append((kind, payload)))
            return {"index": index, "events": events, "result": result}
        except Exception:
            return {"index": index, "error": traceback.format_exc()}


def _run_ray(
    make_worker: Callable[[], Worker], tasks: Sequence[Any], handler: Handler, workers: int
) -> None:
    import ray
    from ray.util import ActorPool

    if not ray.is_initialized():
        ray.init(
            runtime_env={"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}},
            log_to_driver=False,
        )
    count = workers if workers > 0 else int(ray.cluster_resources().get("CPU", 1))
    actor_cls = ray.remote(num_cpus=1)(_TaskActor)
    actors = [actor_cls.remote(make_worker) for _ in range(min(count, len(tasks)))]
    # A task's events arrive with its result, so a round's attempt lines are written just
    # before the line that commits the round: resume works as with local workers.
    try:
        for out in ActorPool(actors).map_unordered(
            lambda actor, item: actor.run.remote(*item), list(enumerate(tasks))
        ):
            task = tasks[out["index"]]
            if "error" in out:
                handler.on_error(task, out["error"])
                continue
            for kind, payload in out["events"]:
                handler.on_event(kind, payload)
            handler.on_done(task, out["result"])
    finally:
        for actor in actors:
            ray.kill(actor)
