#!/usr/bin/env python3
"""Render every Drake diagram of the project to diagrams/*.svg (and the Graphviz sources *.dot).

    python diagrams/render.py            # re-render; commit the result
    python diagrams/render.py --check    # exit 1 if a committed picture is out of date (the test does this)

The folder is this script's own (the repository's diagrams/), wherever it is run from.
"""

import sys
from pathlib import Path

from stackitup_drake.systems.render import main

if __name__ == "__main__":
    sys.exit(main(["--out", str(Path(__file__).resolve().parent), *sys.argv[1:]]))
