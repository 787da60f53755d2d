"""The sketch pad's jobs: builds and robot runs, one at a time, in a warm worker process.

The work runs in a child process (worker.py), not in a thread of the web server: Drake's Meshcat (the 3D
replays) must be destroyed on the thread that made it, which Python's garbage collector does not promise
in a threaded server, and a crash in a native library then fails one job instead of the server. The child
loads the relation models once and keeps them, so every build after the first is warm.

A second job while one runs is refused with a message (the page keeps the drawing): two at once would
only share two cores. Cancelling asks the worker to stop at the job's next progress line (a grounding
iteration, a robot phase); a cancelled or failed build leaves no output folder.
"""

from __future__ import annotations

import itertools
import json
import logging
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from stackitup_drake.errors import StackitupError

log = logging.getLogger("stackitup.app")

QUEUED, RUNNING, DONE, FAILED, CANCELLED = "queued", "running", "done", "failed", "cancelled"
FINISHED = {DONE, FAILED, CANCELLED}


class Busy(StackitupError):
    """Another job is still running."""


@dataclass
class Job:
    id: str
    kind: str  # "build" or "execute"
    folder: Path  # what the job writes (a build's output folder)
    state: str = QUEUED
    messages: list[str] = field(default_factory=list)
    result: dict[str, Any] | None = None
    error: str | None = None
    started: float = field(default_factory=time.perf_counter)
    seconds: float | None = None
    on_done: Callable[[Job], None] | None = None  # the server's own bookkeeping, run once the job is done

    def view(self, since: int = 0) -> dict[str, Any]:
        """The job's state for the page: the progress lines from ``since`` on, and the result once done."""
        return {"id": self.id, "kind": self.kind, "state": self.state, "messages": self.messages[since:],
                "next": len(self.messages), "result": self.result, "error": self.error,
                "seconds": None if self.seconds is None else round(self.seconds, 2)}


class JobRunner:
    """Sends jobs to the worker process and keeps every job's record for the page to poll. The worker is
    started here and again whenever it dies."""

    def __init__(self, threads: int | None = None, preload: bool = True):
        self._jobs: dict[str, Job] = {}
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._ids = itertools.count(1)
        self._running: Job | None = None
        self._options = {"threads": threads, "preload": preload}
        self._closed = False
        self._start_worker()

    def _start_worker(self) -> None:
        # `python -m stackitup_drake.app.worker FD` on one end of a socket pair: a fresh interpreter (no fork of
        # a process holding Drake or torch threads), and unlike multiprocessing's spawn it does not run the
        # caller's main script again, so a script without a __main__ guard can start a pad too.
        ours, theirs = socket.socketpair()
        self._process = subprocess.Popen(
            [sys.executable, "-m", "stackitup_drake.app.worker", str(theirs.fileno()), json.dumps(self._options)],
            pass_fds=(theirs.fileno(),))
        theirs.close()
        self._conn = Connection(ours.detach())
        threading.Thread(target=self._listen, args=(self._conn, self._process), name="pad-listener",
                         daemon=True).start()

    def _send(self, message: tuple) -> None:
        with self._send_lock:
            self._conn.send(message)

    def get(self, job_id: str) -> Job | None:
        return self._jobs.get(job_id)

    @property
    def running(self) -> Job | None:
        return self._running

    def submit(self, kind: str, folder: Callable[[str], Path], payload: dict[str, Any],
               on_done: Callable[[Job], None] | None = None) -> Job:
        """Start a ``kind`` job (worker.WORK) on ``payload``, or raise Busy; ``folder(job_id)`` names the
        folder it writes."""
        with self._lock:
            if self._running is not None:
                busy = self._running
                raise Busy(f"a {busy.kind} is still running ({time.perf_counter() - busy.started:.0f} s so far): "
                           "wait for it or cancel it")
            job_id = f"{kind}-{next(self._ids)}"
            job = Job(job_id, kind, folder(job_id), on_done=on_done)
            self._jobs[job_id] = job
            self._running = job
        self._send(("run", job_id, kind, str(job.folder), payload))
        return job

    def cancel(self, job_id: str) -> Job | None:
        job = self._jobs.get(job_id)
        if job is not None and job.state not in FINISHED:
            self._send(("cancel", job_id))
        return job

    def close(self) -> None:
        """Stop the worker process."""
        self._closed = True
        try:
            self._send(("stop",))
        except OSError:
            pass
        try:
            self._process.wait(5)
        except subprocess.TimeoutExpired:
            self._process.kill()

    def _finish(self, job: Job, state: str, result: dict | None = None, error: str | None = None) -> None:
        job.result, job.error = result, error
        if state == DONE and job.on_done is not None:
            job.on_done(job)
        job.seconds = time.perf_counter() - job.started
        job.state = state
        with self._lock:
            if self._running is job:
                self._running = None

    def _listen(self, conn, process) -> None:
        while True:
            try:
                message = conn.recv()
            except (EOFError, OSError):
                break
            kind, job_id, *rest = message
            job = self._jobs.get(job_id)
            if job is None:
                continue
            if kind == "started":
                job.state = RUNNING
            elif kind == "say":
                job.messages.append(rest[0])
            elif kind == "done":
                self._finish(job, DONE, result=rest[0])
            elif kind == "failed":
                self._finish(job, FAILED, error=rest[0])
            elif kind == "cancelled":
                self._finish(job, CANCELLED, error="cancelled")
        try:
            code = process.wait(5)
        except subprocess.TimeoutExpired:
            process.kill()
            code = process.wait()
        if self._closed or self._process is not process:
            return
        job = self._running
        if job is not None:  # the worker died under it (a crash in a native library, or killed)
            self._finish(job, FAILED, error=f"the worker process stopped (exit code {code}) during this job; "
                                            "it has been restarted, with the models loaded again")
        log.warning("the pad's worker process stopped (exit code %s); restarting it", code)
        self._start_worker()
