"""Take the README's screenshot of the sketch pad: the shipped example sketch uploaded (read by the sketch
reader, shown behind its editable boxes), built, the answer beside it.

    python scripts/pad_screenshot.py --out docs/sketch_pad.png

Needs the app extra and Chromium with its driver (apt-get install chromium chromium-driver).
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

from stackitup_drake.api import example_sketch_path
from stackitup_drake.app import make_server
from stackitup_drake.app.driver import PadPage, browser_available, chrome


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/sketch_pad.png"))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    why = browser_available()
    if why:
        print(f"pad_screenshot: {why}", file=sys.stderr)
        return 2
    server, sock, pad = make_server(port=0)
    threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    driver = chrome(1600, 1250)
    try:
        page = PadPage(driver, f"http://127.0.0.1:{sock.getsockname()[1]}/")
        page.upload("upload-sketch", example_sketch_path())
        kind, text = page.wait_message(60)
        print(f"read: {text}")
        verdict = page.build(timeout=300, seed=args.seed)
        print(f"verdict: {verdict['text']} ({verdict['seconds']:.1f} s from Build)")
        time.sleep(3)  # the Meshcat frame loads and draws
        driver.execute_script("window.scrollTo(0, 0)")
        args.out.parent.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(args.out))
        print(f"wrote {args.out}")
    finally:
        driver.quit()
        server.should_exit = True
        pad.jobs.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
