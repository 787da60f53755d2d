"""The sketch pad: a local web app to draw a structure in the browser and see the stable 3D answer.

``stackitup serve`` (needs the ``app`` extra: ``pip install 'stackitup-drake[app]'``) starts it on
http://127.0.0.1:8765. The page (static/) draws boxes of the library's types, freehand strokes or an
uploaded photo (read by the sketch reader, its detections editable), builds in a warm worker process
(server.py; one job at a time: jobs.py, worker.py) and shows the front view, the
Meshcat replay, the verdict and the relation graph; Execute runs the simulated FR3 on the result.
"""

from __future__ import annotations

import ipaddress
import socket
import sys
from pathlib import Path

from stackitup_drake.errors import StackitupError

DEFAULT_PORT = 8765


def is_local(host: str) -> bool:
    """Whether ``host`` names this machine only (a loopback address or 'localhost')."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on host:port (0: any free port), or StackitupError in one line."""
    try:
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
    except OSError as exc:
        raise StackitupError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.listen(64)
    return sock


def make_server(library=None, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                work_dir: str | Path | None = None, threads: int | None = None, preload: bool = True):
    """The pad's uvicorn server, bound (``server.run(sockets=[sock])`` serves it), its socket and its
    PadServer. ``preload``: the worker loads every relation model at once, so that the first build is warm;
    ``threads``: its torch threads (default as `stackitup build`)."""
    try:
        import uvicorn

        from stackitup_drake.app.server import PadServer, create_app
    except ImportError as exc:
        raise StackitupError(f"the sketch pad needs the app extra ({exc.name} is missing): "
                             "pip install 'stackitup-drake[app]'") from None
    sock = bind(host, port)  # before the worker starts: a port in use is refused at once
    pad = PadServer(library, work_dir, threads=threads, preload=preload)
    config = uvicorn.Config(create_app(pad), log_level="warning", lifespan="off")
    return uvicorn.Server(config), sock, pad


def serve(library=None, *, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
          work_dir: str | Path | None = None, threads: int | None = None) -> None:
    """Run the pad until interrupted (``stackitup serve``)."""
    server, sock, pad = make_server(library, host=host, port=port, work_dir=work_dir, threads=threads)
    address = sock.getsockname()
    url_host = f"[{address[0]}]" if ":" in address[0] else address[0]
    print(f"stackitup sketch pad: http://{url_host}:{address[1]}/  (library {pad.library.name}; "
          f"work folder {pad.work}; Ctrl-C stops it)", file=sys.stderr, flush=True)
    if not is_local(host):
        print(f"warning: listening on {host}: anyone who can reach this machine can use the pad",
              file=sys.stderr, flush=True)
    try:
        server.run(sockets=[sock])
    finally:
        pad.jobs.close()


__all__ = ["DEFAULT_PORT", "is_local", "make_server", "serve"]
