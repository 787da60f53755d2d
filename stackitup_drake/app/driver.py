"""Drive the sketch pad in a real browser from Python (Selenium and Chromium): what the browser tests and
benchmarks/sketch_pad.py do, usable for scripted demos. Every box is drawn by mouse events on the canvas,
as a person would draw it.

>>> driver = chrome()
>>> page = PadPage(driver, "http://127.0.0.1:8765/")
>>> page.draw_box([300, 400, 340, 500], "column")
>>> verdict = page.build()
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path

CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
CHROMEDRIVER = "chromedriver"


def browser_available() -> str | None:
    """Why no browser can be driven here, or None where Chromium and its driver are installed."""
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (pip install selenium)"
    if not any(shutil.which(name) for name in CHROMIUM):
        return "Chromium is not installed (apt-get install chromium chromium-driver)"
    if shutil.which(CHROMEDRIVER) is None:
        return "chromedriver is not installed (apt-get install chromium-driver)"
    return None


def chrome(width: int = 1700, height: int = 1300):
    """A headless Chromium (Debian's, with its driver)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                "--enable-unsafe-swiftshader", f"--window-size={width},{height}"):
        options.add_argument(arg)
    binary = next((shutil.which(name) for name in CHROMIUM if shutil.which(name)), None)
    if binary:
        options.binary_location = binary
    return webdriver.Chrome(service=Service(shutil.which(CHROMEDRIVER)), options=options)


class PadPage:
    """The pad's page in ``driver``, opened at ``url``."""

    def __init__(self, driver, url: str, timeout: float = 30.0):
        from selenium.webdriver.common.by import By
        from selenium.webdriver.support.ui import WebDriverWait

        self.driver, self.By = driver, By
        driver.get(url)
        WebDriverWait(driver, timeout).until(lambda d: d.find_elements(By.CSS_SELECTOR, ".swatch[data-type]")
                                             and d.execute_script("return pad.library !== null"))

    def element(self, element_id: str):
        return self.driver.find_element(self.By.ID, element_id)

    def pick_type(self, type_name: str | None) -> None:
        """Click the palette's swatch of ``type_name`` (None: auto)."""
        self.driver.find_element(self.By.CSS_SELECTOR, f'.swatch[data-type="{type_name or ""}"]').click()

    def _to_viewport(self, x: float, y: float) -> tuple[int, int]:
        """The viewport pixel over the canvas pixel nearest to (x, y) (the pad rounds the pointer to whole
        canvas pixels; the canvas may sit at a fractional viewport position)."""
        r = self.driver.execute_script(
            "const c = document.getElementById('canvas'), r = c.getBoundingClientRect();"
            "return [r.left, r.top, r.width / c.width, r.height / c.height];")
        return round(r[0] + round(x) * r[2]), round(r[1] + round(y) * r[3])

    def set_snap(self, on: bool) -> None:
        """Turn edge snapping on or off (off: boxes land exactly where they are drawn)."""
        box = self.element("snap")
        if box.is_selected() != on:
            box.click()

    def drag(self, x0: float, y0: float, x1: float, y1: float, steps: int = 4) -> None:
        """Press the mouse at canvas pixel (x0, y0), move to (x1, y1) in ``steps``, release."""
        self.stroke([(x0 + (x1 - x0) * k / steps, y0 + (y1 - y0) * k / steps) for k in range(steps + 1)])

    def stroke(self, points: list[tuple[float, float]]) -> None:
        """One pen stroke through ``points`` (canvas pixels): press, move through them, release."""
        from selenium.webdriver.common.actions.action_builder import ActionBuilder

        actions = ActionBuilder(self.driver)
        mouse = actions.pointer_action
        viewport = [self._to_viewport(x, y) for x, y in points]
        mouse.move_to_location(*viewport[0])
        mouse.pointer_down()
        for v in viewport[1:]:
            mouse.move_to_location(*v)
        mouse.pointer_up()
        actions.perform()

    def draw_outline(self, box: list[float], type_name: str | None, steps: int = 8) -> None:
        """Draw the outline of ``box`` [x0, y0, x1, y1] freehand with the Pen, in ``type_name``'s colour."""
        self.element("tool-pen").click()
        self.pick_type(type_name)
        x0, y0, x1, y1 = box
        corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
        points = [(a + (c - a) * k / steps, b + (d - b) * k / steps)
                  for (a, b), (c, d) in zip(corners, corners[1:]) for k in range(steps)]
        self.stroke([*points, (x0, y0)])

    def draw_box(self, box: list[float], type_name: str | None) -> None:
        """Draw the box [x0, y0, x1, y1] (canvas pixels, y down) of ``type_name`` with the Box tool."""
        self.element("tool-box").click()
        self.pick_type(type_name)
        self.drag(*box)

    def boxes(self) -> list[dict]:
        """The pad's boxes as the page holds them."""
        return self.driver.execute_script("return pad.boxes")

    def build(self, timeout: float = 300.0, seed: int | None = None) -> dict:
        """Press Build and wait until it has come to an end (a verdict, a refusal or an error); returns the
        verdict's state, text and counts, the message line, the build's record and the seconds from the
        click to the end."""
        from selenium.webdriver.support.ui import WebDriverWait

        if seed is not None:
            field = self.element("seed")
            field.clear()
            field.send_keys(str(seed))
        before = self.driver.execute_script("return pad.settled")
        started = time.perf_counter()
        self.element("build").click()
        WebDriverWait(self.driver, timeout, poll_frequency=0.05).until(
            lambda d: d.execute_script("return pad.settled") > before)
        seconds = time.perf_counter() - started
        verdict = self.element("verdict")
        return {"state": verdict.get_attribute("data-state"), "text": verdict.text,
                "blocks": verdict.get_attribute("data-blocks"), "hidden": verdict.get_attribute("data-hidden"),
                "message": self.element("message").text, "seconds": seconds,
                "build": self.driver.execute_script("return pad.build")}

    def upload(self, input_id: str, path: str | Path) -> None:
        """Choose ``path`` in the file input ``input_id`` (upload-sketch or upload-library)."""
        self.element(input_id).send_keys(str(Path(path).resolve()))

    def wait_message(self, timeout: float = 30.0) -> tuple[str, str]:
        """Wait until the message line says something; returns (its class, its text)."""
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(self.driver, timeout).until(
            lambda d: d.find_element(self.By.ID, "message").text.strip()
            and not d.find_element(self.By.ID, "message").text.endswith("…"))
        m = self.element("message")
        return m.get_attribute("class"), m.text
