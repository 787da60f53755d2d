"""The sketch pad (stackitup serve): the real server with its warm worker process, through HTTP and through
a real headless Chromium that draws by mouse events."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
import uuid
import zipfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("starlette")
pytest.importorskip("uvicorn")

from stackitup_drake.app import is_local, make_server
from stackitup_drake.app.driver import PadPage, browser_available, chrome
from stackitup_drake.blocks import BlockLibrary

DATA = Path(__file__).resolve().parent / "data"
ARCH = [({"box": [300, 400, 340, 500], "type": "column"}), ({"box": [420, 400, 460, 500], "type": "column"}),
        ({"box": [290, 380, 470, 400], "type": "board"})]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    srv, sock, pad = make_server(host="127.0.0.1", port=0, work_dir=tmp_path_factory.mktemp("pad"))
    thread = threading.Thread(target=srv.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.time() + 30
    while not srv.started and time.time() < deadline:
        time.sleep(0.05)
    assert srv.started
    yield SimpleNamespace(url=f"http://127.0.0.1:{sock.getsockname()[1]}", pad=pad)
    srv.should_exit = True
    thread.join(10)
    pad.jobs.close()


@pytest.fixture
def default_library(server):
    yield
    server.pad.library = BlockLibrary.default()


def call(url: str, body=None, *, files: dict[str, tuple[str, bytes]] | None = None, method: str | None = None):
    """(status, parsed JSON or raw bytes) of one request."""
    headers, data = {}, None
    if files is not None:
        boundary = uuid.uuid4().hex
        parts = []
        for field, (name, content) in files.items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{field}"; filename="{name}"\r\n'
                         "Content-Type: application/octet-stream\r\n\r\n".encode() + content + b"\r\n")
        data = b"".join(parts) + f"--{boundary}--\r\n".encode()
        headers["Content-Type"] = f"multipart/form-data; boundary={boundary}"
    elif body is not None:
        data = body if isinstance(body, bytes) else json.dumps(body).encode()
        headers["Content-Type"] = "application/json"
    request = urllib.request.Request(url, data=data, headers=headers, method=method or ("POST" if data else "GET"))
    try:
        with urllib.request.urlopen(request, timeout=60) as response:
            status, raw, kind = response.status, response.read(), response.headers.get("Content-Type", "")
    except urllib.error.HTTPError as exc:
        status, raw, kind = exc.code, exc.read(), exc.headers.get("Content-Type", "")
    return status, json.loads(raw) if "json" in kind else raw


def wait_job(server, job_id: str, timeout: float = 240) -> dict:
    deadline = time.time() + timeout
    while time.time() < deadline:
        status, view = call(f"{server.url}/api/jobs/{job_id}")
        assert status == 200
        if view["state"] in ("done", "failed", "cancelled"):
            return view
        time.sleep(0.1)
    raise AssertionError(f"{job_id} did not finish in {timeout} s")


def one_line(message: str) -> bool:
    return "\n" not in message and "Traceback" not in message and len(message) < 400


# --- through HTTP ---------------------------------------------------------------------------------------------

def test_the_pad_builds_the_boxes_it_is_sent_and_serves_every_output(server):
    status, answer = call(f"{server.url}/api/build", {"boxes": ARCH, "seed": 0})
    assert status == 200
    view = wait_job(server, answer["job"])
    assert view["state"] == "done", view["error"]
    result = view["result"]
    assert result["stable"] and result["blocks"] == 3 and result["hidden"] == 0
    assert result["types"] == ["column", "column", "board"] and result["order"] is not None
    assert any(line.startswith("iteration 0") for line in view["messages"])  # the loop's progress, line by line
    status, png = call(server.url + result["files"]["front_view.png"])
    assert status == 200 and png[:8] == b"\x89PNG\r\n\x1a\n"
    status, structure = call(server.url + result["files"]["structure.json"])
    assert structure["stable"] and [b["type"] for b in structure["blocks"]] == result["types"]
    status, html = call(server.url + result["files"]["view3d.html"])
    assert status == 200 and b"meshcat" in html.lower()
    status, raw = call(server.url + result["zip"])
    names = set(zipfile.ZipFile(io.BytesIO(raw)).namelist())
    assert {"structure.json", "pad_sketch.json", "front_view.png", "graph.svg", "view3d.html"} <= names
    # the folder holds the pad's boxes as a vector sketch that `stackitup build` reads the same way
    sketch = json.loads(zipfile.ZipFile(io.BytesIO(raw)).read("pad_sketch.json"))
    assert sketch["units"] == "px" and sketch["boxes"] == ARCH
    # outside the build's folder nothing is served
    assert call(f"{server.url}/jobs/{answer['job']}/files/..%2F..%2Fetc%2Fpasswd")[0] == 404
    assert call(f"{server.url}/jobs/nope/files/structure.json")[0] == 404


def test_bad_build_requests_are_refused_in_one_line_before_any_work(server):
    cases = [
        ({"boxes": []}, "nothing to build"),
        ({"boxes": ARCH, "seed": -1}, "seed"),
        ({"boxes": ARCH, "seed": "zero"}, "seed"),
        ({"boxes": [{"box": [0, 0, 10, 10], "type": "no_such_type"}]}, "no_such_type"),
        ({"boxes": [{"box": [0, 0, 10], "type": "column"}]}, "boxes"),
        (b"{not json", "not JSON"),
    ]
    for body, words in cases:
        status, answer = call(f"{server.url}/api/build", body)
        assert status == 400, (body, answer)
        assert words in answer["error"] and one_line(answer["error"]), answer
    assert server.pad.jobs.running is None


def test_bad_uploads_and_libraries_get_a_clear_message(server, tmp_path, default_library):
    import cv2

    not_an_image = ("drawing.png", b"this is not a picture")
    status, answer = call(f"{server.url}/api/read", files={"sketch": not_an_image})
    assert status == 400 and "drawing.png" in answer["error"] and one_line(answer["error"])
    status, answer = call(f"{server.url}/api/read", files={"sketch": ("notes.exe", b"MZ...")})
    assert status == 400 and "not an image" in answer["error"]
    status, answer = call(f"{server.url}/api/read", files={"sketch": ("empty.png", b"")})
    assert status == 400 and "empty" in answer["error"]
    huge = cv2.imencode(".png", np.full((8, 9000, 3), 255, np.uint8))[1].tobytes()  # wider than the reader takes
    status, answer = call(f"{server.url}/api/read", files={"sketch": ("wide.png", huge)})
    assert status == 400 and "8000" in answer["error"] and one_line(answer["error"])
    bad_library = json.dumps({"name": "x", "units": "m",
                              "types": {"a": {"size": [0.1, 0.1], "color": "#ff0000", "mass": 1}}})
    status, answer = call(f"{server.url}/api/library", files={"library": ("mine.json", bad_library.encode())})
    assert status == 400 and "mine.json" in answer["error"] and "size" in answer["error"]
    status, answer = call(f"{server.url}/api/library", files={"library": ("mine.json", b"\xff\xfe")})
    assert status == 400 and "not a JSON block library" in answer["error"]
    assert call(f"{server.url}/api/library")[1]["name"] == "toy-blocks"  # a refused library changes nothing
    # a readable photo is read by the sketch reader, with its boxes for the page to correct
    status, answer = call(f"{server.url}/api/library",
                          files={"library": ("library.json", (DATA / "library.json").read_bytes())})
    assert status == 200 and answer["types"]
    photo = DATA / "dev" / "stack2--marker.jpg"
    status, answer = call(f"{server.url}/api/read", files={"sketch": (photo.name, photo.read_bytes())})
    assert status == 200 and len(answer["boxes"]) == 2 and answer["width"] > 0
    assert call(server.url + answer["image"])[0] == 200


def test_a_second_job_waits_its_turn_and_a_job_can_be_cancelled(server):
    boxes = [{"box": [100 + 60 * k, 460, 140 + 60 * k, 560], "type": "column"} for k in range(4)]
    boxes += [{"box": [90, 440, 330, 460], "type": "long"}, {"box": [150, 400, 180, 440], "type": "cube_s"}]
    status, first = call(f"{server.url}/api/build", {"boxes": boxes, "seed": 1})
    assert status == 200
    status, second = call(f"{server.url}/api/build", {"boxes": ARCH})
    assert status == 409 and "still running" in second["error"]
    status, _ = call(f"{server.url}/api/jobs/{first['job']}/cancel", method="POST")
    assert status == 200
    view = wait_job(server, first["job"])
    assert view["state"] == "cancelled"
    assert not (server.pad.work / "builds" / first["job"]).exists()  # nothing half-written is left
    assert call(f"{server.url}/jobs/{first['job']}/download.zip")[0] == 404
    status, again = call(f"{server.url}/api/build", {"boxes": ARCH})  # the worker goes on with the next
    assert wait_job(server, again["job"])["state"] == "done"


def test_a_crashed_worker_fails_its_job_with_a_message_and_is_restarted(server):
    status, answer = call(f"{server.url}/api/build", {"boxes": ARCH, "seed": 2})
    assert status == 200
    deadline = time.time() + 30
    while server.pad.jobs.get(answer["job"]).state == "queued" and time.time() < deadline:
        time.sleep(0.02)
    server.pad.jobs._process.kill()  # as a segfault in a native library would end it
    view = wait_job(server, answer["job"])
    assert view["state"] == "failed" and "worker process stopped" in view["error"]
    status, again = call(f"{server.url}/api/build", {"boxes": ARCH})
    assert status == 200 and wait_job(server, again["job"])["state"] == "done"


def test_serve_listens_on_this_machine_only_unless_told(tmp_path):
    assert is_local("127.0.0.1") and is_local("localhost") and is_local("::1")
    assert not is_local("0.0.0.0") and not is_local("192.168.1.4")
    busy = __import__("socket").socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    port = busy.getsockname()[1]
    proc = subprocess.run([sys.executable, "-m", "stackitup_drake.cli", "serve", "--port", str(port)],
                          capture_output=True, text=True, timeout=60)
    busy.close()
    assert proc.returncode == 2 and f"127.0.0.1:{port}" in proc.stderr and one_line(proc.stderr.strip())


# --- in a real browser -----------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def page(server):
    why = browser_available()
    if why is not None:
        if os.environ.get("CI"):
            pytest.fail(f"the browser tests must run in CI: {why}")
        pytest.skip(why)
    driver = chrome()
    yield SimpleNamespace(driver=driver, url=server.url + "/")
    driver.quit()


def test_an_arch_drawn_by_mouse_builds_shows_its_answer_and_the_fr3_builds_it(page, server, tmp_path):
    from selenium.webdriver.support.ui import WebDriverWait

    pad = PadPage(page.driver, page.url)
    for item in ARCH:
        pad.draw_box(item["box"], item["type"])
    drawn = pad.boxes()
    assert [b["type"] for b in drawn] == ["column", "column", "board"]
    for b, item in zip(drawn, ARCH):  # mouse events land within a pixel of where they were aimed
        assert np.allclose([b["x0"], b["y0"], b["x1"], b["y1"]], item["box"], atol=1.0)
    verdict = pad.build(timeout=240)
    assert verdict["state"] == "stable", verdict
    assert verdict["blocks"] == "3" and verdict["hidden"] == "0" and "stable" in verdict["text"]
    driver = page.driver
    assert driver.execute_script("return document.getElementById('front-view').complete "
                                 "&& document.getElementById('front-view').naturalWidth") > 0
    assert driver.execute_script("return document.getElementById('graph').naturalWidth") > 0
    assert "/view3d.html" in pad.element("view3d").get_attribute("src")
    assert pad.element("download-zip").get_attribute("href").endswith("download.zip")
    assert pad.element("execute").is_enabled()
    shot = tmp_path / "pad.png"
    time.sleep(1.0)  # the Meshcat frame draws
    driver.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000
    # Execute: the simulated FR3 builds it, and the page shows its replay
    settled = driver.execute_script("return pad.settled")
    pad.element("execute").click()
    WebDriverWait(driver, 600, poll_frequency=0.2).until(lambda d: d.execute_script("return pad.settled") > settled)
    robot = pad.element("robot-verdict")
    assert robot.get_attribute("data-state") == "built", (robot.text, pad.element("message").text)
    assert robot.text.startswith("built 3 blocks") and "0 collisions" in robot.text
    assert pad.element("replay").get_attribute("src").endswith("/replay.html")


def test_freehand_strokes_are_read_into_typed_boxes(page):
    """The arch drawn with the Pen, each outline in its type's colour, and Read strokes: the sketch reader
    finds the three blocks, of their types, where they were drawn."""
    pad = PadPage(page.driver, page.url)
    for item in ARCH:
        pad.draw_outline(item["box"], item["type"])
    pad.element("read-strokes").click()
    kind, text = pad.wait_message()
    assert kind == "info" and text.startswith("read 3 block(s)"), text
    boxes = sorted(pad.boxes(), key=lambda b: (b["y0"], b["x0"]))
    expected = sorted(ARCH, key=lambda item: (item["box"][1], item["box"][0]))
    assert [b["type"] for b in boxes] == [item["type"] for item in expected]
    for b, item in zip(boxes, expected):
        assert np.allclose([b["x0"], b["y0"], b["x1"], b["y1"]], item["box"], atol=2.5)
    assert page.driver.execute_script("return pad.strokes.length") == 0


def test_a_bad_upload_shows_an_error_and_keeps_the_drawing(page, tmp_path):
    pad = PadPage(page.driver, page.url)
    pad.draw_box([300, 400, 340, 500], "column")
    bad = tmp_path / "photo.png"
    bad.write_text("not a picture at all")
    pad.upload("upload-sketch", bad)
    kind, text = pad.wait_message()
    assert kind == "error" and "photo.png" in text
    assert len(pad.boxes()) == 1
    bad_library = tmp_path / "blocks.json"
    bad_library.write_text('{"name": "x", "types": {}}')
    pad.upload("upload-library", bad_library)
    kind, text = pad.wait_message()
    assert kind == "error" and "blocks.json" in text
    # Build with a box the library's types cannot explain is refused on the page, in one line
    pad.element("seed").clear()
    pad.element("seed").send_keys("-3")
    verdict = pad.build(timeout=30)
    assert "seed" in verdict["message"] and verdict["state"] != "stable"


def test_a_dev_sketch_drawn_on_the_pad_builds_as_its_vector_file(page, server, tmp_path, default_library):
    """The manifest's boxes drawn by mouse give the relation graph and the structure that the same boxes
    give as a vector sketch file to `stackitup build` (same library, same seed): identical."""
    entry = next(e for e in json.loads((DATA / "dev" / "manifest.json").read_text()) if e["case"] == "counterweight")
    pad = PadPage(page.driver, page.url)
    pad.upload("upload-library", DATA / "library.json")
    kind, text = pad.wait_message()
    assert kind == "info" and "loaded" in text, text
    pad.set_snap(False)  # the boxes are given exactly
    for type_name, *box in entry["boxes_px"]:
        pad.draw_box(box, type_name)
    verdict = pad.build(timeout=240, seed=3)
    assert verdict["state"] in ("stable", "unstable"), verdict
    build = verdict["build"]
    _, from_pad = call(server.url + build["result"]["files"]["structure.json"])

    vector = tmp_path / "boxes.json"
    # a mouse lands on whole pixels: the file holds the manifest's boxes rounded to them
    boxes = [{"box": [round(v) for v in box], "type": t} for t, *box in entry["boxes_px"]]
    vector.write_text(json.dumps({"units": "px", "boxes": boxes}))
    out = tmp_path / "cli"
    proc = subprocess.run([sys.executable, "-m", "stackitup_drake.cli", "build", str(vector), "--library",
                           str(DATA / "library.json"), "--seed", "3", "--no-replay", "--out", str(out)],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    from_file = json.loads((out / "structure.json").read_text())
    graphs = [doc["graph"] for doc in (from_pad, from_file)]
    assert graphs[0]["relations"] == graphs[1]["relations"]
    assert [(b["id"], b["type"]) for b in graphs[0]["blocks"]] == [(b["id"], b["type"]) for b in graphs[1]["blocks"]]
    assert from_pad["stable"] == from_file["stable"] and from_pad["order"] == from_file["order"]
    assert [(b["type"], b["hidden"], b["position"]) for b in from_pad["blocks"]] == [
        (b["type"], b["hidden"], b["position"]) for b in from_file["blocks"]]
