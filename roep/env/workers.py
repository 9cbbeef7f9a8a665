"""Rendering in worker processes: `env.workers=N` renderers, each with its own SAPIEN scene.

Scenes are still drawn in the main process (one sampler, one seed) and a frame depends only on its
scene and view, so the episodes are those of one renderer, scene for scene and frame for frame
(tests/test_workers.py). A step's frames are split into N contiguous chunks, one per worker.
Workers are spawned, not forked (a Vulkan context does not survive a fork), and each gets an equal
share of the cores for lavapipe's threads unless LP_NUM_THREADS is set.
"""
from __future__ import annotations

import logging
import multiprocessing
import os

from roep.devices import resolve_workers, usable_cores
from roep.scenes import SceneSampler
from roep.scenes.geometry import check_framing, frame_shape

from .renderer import RenderDeviceError, TabletopRenderer

log = logging.getLogger(__name__)


def make_renderer(resolution: int, workers=1, shader: str = "minimal", framing: str = "square"):
    """A TabletopRenderer (workers=1) or a RenderPool of that many processes; both have `render`,
    `render_many`, `resolution`, `framing`, `height` and `width`."""
    count = resolve_workers(workers)
    if count == 1:
        return TabletopRenderer(resolution, shader, framing)
    log.info("starting %d render worker processes (%d px); each compiles its shaders first", count, resolution)
    return RenderPool(resolution, count, shader, framing)


def _serve(conn, resolution: int, shader: str, threads: int, framing: str) -> None:
    """A worker: build a renderer, then render each list of (scene, view, visible) it is sent."""
    os.environ.setdefault("LP_NUM_THREADS", str(threads))  # before the Vulkan driver starts
    try:
        renderer = TabletopRenderer(resolution, shader, framing)
        renderer.render(SceneSampler("L1", seed=0).sample(), 0)  # compiles the shaders now, not in the first step
    except Exception as exc:  # no Vulkan device in the worker: say so in the main process
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", None))
    while True:
        jobs = conn.recv()
        if jobs is None:
            return
        try:
            conn.send(("ok", [renderer.render(scene, view, visible) for scene, view, visible in jobs]))
        except Exception as exc:
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class RenderPool:
    """`workers` renderer processes behind the TabletopRenderer interface."""

    def __init__(self, resolution: int = 256, workers: int = 2, shader: str = "minimal", framing: str = "square"):
        if not isinstance(workers, int) or workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
        self.resolution, self.shader, self.workers = int(resolution), shader, workers
        self.framing = check_framing(framing)
        self.height, self.width = frame_shape(self.resolution, framing)
        context = multiprocessing.get_context("spawn")
        threads = max(1, usable_cores() // workers)
        self._conns, self._procs = [], []
        for _ in range(workers):
            parent, child = context.Pipe()
            proc = context.Process(target=_serve, args=(child, self.resolution, shader, threads, framing), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        for conn in self._conns:  # all start in parallel; each says when it can render
            status, detail = self._receive(conn)
            if status != "ready":
                self.close()
                raise RenderDeviceError(f"a render worker could not start: {detail}")

    def _receive(self, conn):
        try:
            return conn.recv()
        except EOFError:
            return "error", "the worker process died"

    def render(self, scene, view: int, visible: bool = True):
        return self.render_many([(scene, view)], visible)[0]

    def render_many(self, jobs, visible: bool = True) -> list:
        """(rgb, visible) for each (scene, view) of `jobs`, in order, rendered by the workers."""
        jobs = list(jobs)
        size = -(-len(jobs) // self.workers)  # ceil: contiguous chunks, the last ones may be empty
        chunks = [jobs[k * size:(k + 1) * size] for k in range(self.workers)]
        busy = [(conn, chunk) for conn, chunk in zip(self._conns, chunks) if chunk]
        for conn, chunk in busy:
            conn.send([(scene, view, visible) for scene, view in chunk])
        out, failed = [], None
        for conn, _ in busy:  # receive every answer, even after a failure, so the pipes stay in step
            status, value = self._receive(conn)
            if status == "ok":
                out += value
            else:
                failed = failed or value
        if failed:
            raise RenderDeviceError(f"a render worker failed: {failed}")
        return out

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(None)
                conn.close()
            except (OSError, ValueError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
        self._conns, self._procs = [], []

    def __del__(self):
        self.close()
