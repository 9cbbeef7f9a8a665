"""The reproduction's training runs, several at once: each a train.py subprocess, started once the
model it starts from is there, and the wall clock kept over interrupted invocations."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from roep.io import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Run:
    """One training run of a step: python train.py `args` (a documented command), finished when `done`
    exists. `after`: the run whose model this one starts from (an L1, or a stage of the same run
    directory), and that file; it starts once the file is there (or that run has ended without it:
    it then fails, or trains its own L1). With --jobs > 1 its output goes to
    outputs/<profile>/<name>/reproduce.log (a name DIR/STAGE: that stage's folder)."""
    name: str
    args: list[str]
    done: Path
    after: tuple[str, Path] | None = None


class WallClock:
    """The reproduction's wall-clock seconds over all its invocations (an interrupted one resumes), kept
    in outputs/<profile>/reproduce_clock.json: each invocation's start, seconds so far, --jobs and any
    --curriculum-jobs, rewritten every minute from a background thread, so that a killed invocation
    loses at most that."""

    def __init__(self, path: Path, jobs: int, curriculum_jobs: int | None = None):
        self.path, self.started = path, time.time()
        earlier = json.loads(path.read_text())["invocations"] if path.is_file() else []
        self.invocations = [*earlier, {"started": time.strftime("%Y-%m-%dT%H:%M:%S", time.localtime(self.started)),
                                       "seconds": 0.0, "jobs": jobs}]
        if curriculum_jobs is not None:
            self.invocations[-1]["curriculum_jobs"] = curriculum_jobs
        self._stop = threading.Event()
        self.tick()
        threading.Thread(target=self._every_minute, daemon=True).start()

    def _every_minute(self) -> None:
        while not self._stop.wait(60):
            self.tick()

    def tick(self) -> None:
        self.invocations[-1]["seconds"] = round(time.time() - self.started, 1)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, json.dumps({"invocations": self.invocations}, indent=2) + "\n")

    def stop(self) -> None:
        self._stop.set()
        self.tick()


def hms(seconds: float) -> str:
    return time.strftime("%H:%M:%S", time.gmtime(seconds))


def train(queue: list[tuple[str, Run]], start: float, layout, jobs: int) -> list[str]:
    """Train the queued runs, `jobs` at a time, each as its documented command; a run whose `after`
    file is not there yet waits while the run that writes it is queued or training. With jobs > 1
    each run's output goes to its run directory's reproduce.log (one line here as it starts and ends).
    Returns the titles of the steps with a failed run."""
    if not queue:
        return []
    env = dict(os.environ)
    if jobs > 1:  # each run takes its share of the cores for torch (unless the caller chose)
        from roep.devices import usable_cores

        env.setdefault("OMP_NUM_THREADS", str(max(1, usable_cores() // jobs)))
    waiting, running, failed, shown = list(queue), {}, [], None
    say = print if jobs == 1 else tqdm.write
    bar = tqdm(total=len(queue), desc=f"training runs ({jobs} at a time)", unit="run", disable=jobs == 1)
    try:
        while waiting or running:
            active = {run.name for _, run in waiting} | {run.name for _, run, _ in running.values()}
            ready = [item for item in waiting if item[1].after is None or item[1].after[1].is_file()
                     or item[1].after[0] not in active - {item[1].name}]
            for item in ready[:jobs - len(running)]:
                waiting.remove(item)
                title, run = item
                out = None
                if jobs > 1:
                    log = layout.outputs / layout.profile / run.name / "reproduce.log"
                    log.parent.mkdir(parents=True, exist_ok=True)
                    out = log.open("a")
                say(f"[reproduce {hms(time.time() - start)}] {run.name}: python {' '.join(run.args)}"
                    + (f" > {out.name}" if out else ""))
                process = subprocess.Popen([sys.executable, *run.args], cwd=ROOT, env=env, stdout=out,
                                           stderr=subprocess.STDOUT if out else None)
                running[process] = (title, run, out)
            if not running:  # only runs waiting on a run that is neither queued nor training: none here
                raise RuntimeError(f"runs wait on nothing: {[run.name for _, run in waiting]}")
            names = ", ".join(run.name for _, run, _ in running.values())
            if names != shown:  # the bar names the runs training now
                bar.set_postfix_str(shown := names)
            ended = [p for p in running if p.poll() is not None]
            if not ended:
                time.sleep(1.0)
            for process in ended:
                title, run, out = running.pop(process)
                if out:
                    out.close()
                bar.update()
                if process.returncode == 0:
                    say(f"[reproduce {hms(time.time() - start)}] {run.name}: finished")
                else:
                    say(f"[reproduce {hms(time.time() - start)}] {run.name}: FAILED"
                        + (f" (its output: {out.name})" if out else "") + " (its rows stay out of the tables)")
                    failed.append(title)
    finally:
        for process in running:  # interrupted: the runs resume on the next reproduction
            process.terminate()
        for process in running:
            process.wait()
        bar.close()
    return list(dict.fromkeys(failed))
