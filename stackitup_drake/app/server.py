"""The sketch pad's web server (Starlette): the page, the library, reading uploads, builds and robot runs.

Every route answers JSON; a problem with the input is ``{"error": "one line"}`` with status 400 (409 while
another job runs, 413 for an upload over the size limit), never a traceback. The builds run in one warm
worker process (jobs.py): its relation models load once, so a second build, after an edit, runs at warm
speed. Builds go through the same vector-sketch reader as ``stackitup build pad_sketch.json``
(the pad's boxes are written to that file, which is also in the build's folder and zip).
"""

from __future__ import annotations

import io
import json
import logging
import tempfile
import threading
import zipfile
from importlib import resources
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from stackitup_drake import defaults
from stackitup_drake.app.jobs import DONE, Busy, Job, JobRunner
from stackitup_drake.app.worker import RESULT_FILES
from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import StackitupError

log = logging.getLogger("stackitup.app")

MAX_UPLOAD_BYTES = 40 * 2**20  # a phone photo is 3-12 MB; the reader refuses images over 8000 px a side
MAX_LIBRARY_BYTES = 2**20


def static_dir() -> Path:
    return Path(str(resources.files("stackitup_drake").joinpath("app", "static")))


class BadRequest(StackitupError):
    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


class PadServer:
    """The pad's state: the library, the job runner (with its warm worker) and the working folder."""

    def __init__(self, library: str | Path | BlockLibrary | None = None, work_dir: str | Path | None = None,
                 *, threads: int | None = None, preload: bool = True):
        # The library the page draws with; the models live in the worker process (jobs.py).
        self.library = library if isinstance(library, BlockLibrary) else BlockLibrary.resolve(library)
        self.work = Path(work_dir) if work_dir is not None else Path(tempfile.mkdtemp(prefix="stackitup-pad-"))
        (self.work / "uploads").mkdir(parents=True, exist_ok=True)
        (self.work / "builds").mkdir(parents=True, exist_ok=True)
        self.jobs = JobRunner(threads, preload)
        self._uploads = 0
        self._lock = threading.Lock()
        self.builds: dict[str, Job] = {}  # build job id -> its job (its folder holds the outputs)

    # --- the library ---------------------------------------------------------------------------------------
    def library_view(self) -> dict[str, Any]:
        lib = self.library
        return {"name": lib.name, "source": lib.source,
                "types": [{"name": t.name, "size": [float(v) for v in t.size], "color": t.color,
                           "mass": float(t.mass)} for t in lib]}

    def set_library(self, data: bytes, filename: str) -> dict[str, Any]:
        try:
            parsed = json.loads(data.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BadRequest(f"{filename}: not a JSON block library ({exc})") from None
        library = BlockLibrary.from_dict(parsed, source=filename)  # LibraryError names the field
        self.library = library  # the next build's; the worker's models serve every library
        return self.library_view()

    # --- reading a photo, a scan or the pad's own strokes ----------------------------------------------------
    def read_upload(self, data: bytes, filename: str) -> dict[str, Any]:
        from stackitup_drake.sketch.reader import read_sketch_detailed

        suffix = Path(filename).suffix.lower() or ".png"
        if suffix not in {".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".json"}:
            raise BadRequest(f"{filename}: not an image or vector sketch (expected .png, .jpg, .bmp, .tif, .webp "
                             "or .json)")
        with self._lock:
            self._uploads += 1
            upload_id = f"u{self._uploads}"
        path = self.work / "uploads" / f"{upload_id}{suffix}"
        path.write_bytes(data)
        try:
            reading = read_sketch_detailed(path, self.library)
        except StackitupError as exc:  # the reader names the file: the user's name for it, not the server's
            raise BadRequest(str(exc).replace(str(path), filename)) from None
        sketch = reading.sketch
        size = _image_size(path) if suffix != ".json" else None
        return {"upload": upload_id, "image": None if size is None else f"/uploads/{path.name}",
                "width": None if size is None else size[0], "height": None if size is None else size[1],
                "boxes": [{"box": [round(float(v), 1) for v in b.box_px], "type": b.type,
                           "confidence": round(float(b.confidence), 3)} for b in sketch.boxes],
                "warnings": list(sketch.warnings)}

    # --- builds and robot runs (in the worker process: worker.py) ---------------------------------------------
    def start_build(self, body: Any) -> Job:
        from stackitup_drake.sketch.vector import parse_vector

        if not isinstance(body, dict):
            raise BadRequest("the build request must be a JSON object with 'boxes'")
        boxes = body.get("boxes")
        if not isinstance(boxes, list) or not boxes:
            raise BadRequest("nothing to build: draw at least one box")
        seed = body.get("seed", defaults.SEED)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise BadRequest(f"seed must be a whole number >= 0, not {seed!r}")
        sketch = {"units": "px", "y_axis": "down", "boxes": boxes}
        library = self.library
        parse_vector(sketch, library, source="the pad's boxes")  # one line per problem, before any work
        payload = {"sketch": sketch, "library": library.to_dict(), "library_source": library.source, "seed": seed,
                   "hidden_supports": bool(body.get("hidden_supports", True))}

        def done(job: Job) -> None:
            job.result["files"] = {name: f"/jobs/{job.id}/files/{name}" for name in job.result["files"]}
            job.result["zip"] = f"/jobs/{job.id}/download.zip"

        job = self.jobs.submit("build", lambda job_id: self.work / "builds" / job_id, payload, on_done=done)
        self.builds[job.id] = job
        return job

    def start_execute(self, build_id: str) -> Job:
        build = self.builds.get(build_id)
        if build is None or build.state != DONE:
            raise BadRequest(f"no finished build {build_id!r} to execute", 404)
        if build.result.get("order") is None:
            raise BadRequest(f"the robot cannot build this structure: {build.result.get('order_problem')}")

        def done(job: Job) -> None:
            files = {name: f"/jobs/{build_id}/files/{name}" for name in job.result["files"]}
            job.result["files"] = files
            job.result["zip"] = f"/jobs/{build_id}/download.zip"
            build.result["files"] = files  # the build's folder now also holds the robot's outputs

        return self.jobs.submit("execute", lambda _job_id: build.folder, {}, on_done=done)

    def build_folder(self, build_id: str) -> Path:
        build = self.builds.get(build_id)
        if build is None or build.state != DONE:
            raise BadRequest(f"no finished build {build_id!r}", 404)
        return build.folder


def _image_size(path: Path) -> tuple[int, int] | None:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.size
    except Exception:  # the reader read it, so this is only the page's background picture
        return None


def _error(exc: Exception) -> JSONResponse:
    return JSONResponse({"error": str(exc)}, status_code=getattr(exc, "status", 400))


async def _upload(request: Request, field: str, limit: int) -> tuple[bytes, str]:
    length = request.headers.get("content-length")
    if length is not None and length.isdigit() and int(length) > limit + 65536:
        raise BadRequest(f"the upload is {int(length) / 2**20:.1f} MB; at most {limit / 2**20:.0f} MB", 413)
    form = await request.form(max_files=1, max_fields=4, max_part_size=limit)
    upload = form.get(field)
    if upload is None or isinstance(upload, str):
        raise BadRequest(f"no file in the form field {field!r}")
    data = await upload.read()
    if len(data) > limit:
        raise BadRequest(f"{upload.filename}: {len(data) / 2**20:.1f} MB; at most {limit / 2**20:.0f} MB", 413)
    if not data:
        raise BadRequest(f"{upload.filename}: the file is empty")
    return data, upload.filename or "upload"


def create_app(pad: PadServer) -> Starlette:
    """The Starlette app serving ``pad``."""

    async def guarded(call, *args):
        try:
            return await call(*args)
        except StackitupError as exc:
            return _error(exc)
        except Exception as exc:  # a bug: one line for the page, the traceback in the server log
            log.exception("request failed")
            return JSONResponse({"error": f"internal error ({type(exc).__name__}: {exc})"}, status_code=500)

    async def index(request: Request) -> Response:
        return FileResponse(static_dir() / "index.html")

    async def library(request: Request) -> Response:
        async def run():
            if request.method == "POST":
                data, name = await _upload(request, "library", MAX_LIBRARY_BYTES)
                return JSONResponse(pad.set_library(data, name))
            return JSONResponse(pad.library_view())
        return await guarded(run)

    async def read(request: Request) -> Response:
        async def run():
            data, name = await _upload(request, "sketch", MAX_UPLOAD_BYTES)
            return JSONResponse(await run_in_threadpool(pad.read_upload, data, name))
        return await guarded(run)

    async def build(request: Request) -> Response:
        async def run():
            try:
                body = await request.json()
            except (json.JSONDecodeError, UnicodeDecodeError):
                raise BadRequest("the build request is not JSON") from None
            try:
                job = pad.start_build(body)
            except Busy as exc:
                raise BadRequest(str(exc), 409) from None
            return JSONResponse({"job": job.id})
        return await guarded(run)

    async def job_state(request: Request) -> Response:
        job = pad.jobs.get(request.path_params["job"])
        if job is None:
            return _error(BadRequest(f"no job {request.path_params['job']!r}", 404))
        since = request.query_params.get("since", "0")
        return JSONResponse(job.view(int(since) if since.isdigit() else 0))

    async def cancel(request: Request) -> Response:
        job = pad.jobs.cancel(request.path_params["job"])
        if job is None:
            return _error(BadRequest(f"no job {request.path_params['job']!r}", 404))
        return JSONResponse(job.view())

    async def execute(request: Request) -> Response:
        async def run():
            try:
                job = pad.start_execute(request.path_params["job"])
            except Busy as exc:
                raise BadRequest(str(exc), 409) from None
            return JSONResponse({"job": job.id})
        return await guarded(run)

    async def result_file(request: Request) -> Response:
        async def run():
            name = request.path_params["name"]
            path = pad.build_folder(request.path_params["job"]) / name
            if name not in RESULT_FILES or not path.is_file():
                raise BadRequest(f"no file {name!r} in this build", 404)
            return FileResponse(path, headers={"Cache-Control": "no-store"})
        return await guarded(run)

    async def download(request: Request) -> Response:
        async def run():
            job_id = request.path_params["job"]
            folder = pad.build_folder(job_id)
            data = await run_in_threadpool(_zip_folder, folder)
            return Response(data, media_type="application/zip",
                            headers={"Content-Disposition": f'attachment; filename="stackitup-{job_id}.zip"'})
        return await guarded(run)

    async def uploaded(request: Request) -> Response:
        name = request.path_params["name"]
        path = pad.work / "uploads" / name
        if "/" in name or name.startswith(".") or not path.is_file():
            return _error(BadRequest(f"no upload {name!r}", 404))
        return FileResponse(path)

    return Starlette(routes=[
        Route("/", index),
        Route("/favicon.ico", lambda request: Response(status_code=204)),
        Route("/api/library", library, methods=["GET", "POST"]),
        Route("/api/read", read, methods=["POST"]),
        Route("/api/build", build, methods=["POST"]),
        Route("/api/jobs/{job}", job_state),
        Route("/api/jobs/{job}/cancel", cancel, methods=["POST"]),
        Route("/api/jobs/{job}/execute", execute, methods=["POST"]),
        Route("/jobs/{job}/files/{name}", result_file),
        Route("/jobs/{job}/download.zip", download),
        Route("/uploads/{name}", uploaded),
        Mount("/static", StaticFiles(directory=static_dir()), name="static"),
    ])


def _zip_folder(folder: Path) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(folder.iterdir()):
            if path.is_file():
                zf.write(path, path.name)
    return buffer.getvalue()
