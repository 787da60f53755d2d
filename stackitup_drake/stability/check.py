"""One entry point for both judges, returning plain JSON-ready data (the CLI's `stackitup check`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import simulate

METHODS = ("lp", "sim")


def check_structure(
    structure: Structure | str | Path, library: BlockLibrary | None = None, method: str = "lp"
) -> dict[str, Any]:
    """Judge a structure (or a structure file) with the LP ("lp") or the Drake simulation ("sim").

    Returns {"stable", "stability", "falling", "method", "seconds"}: ``stability`` is the fraction of
    blocks that stay in place, ``falling`` their complement's ids, ``seconds`` the wall time taken.
    Masses come from ``library`` for the types it has, else from wood's density and the block's volume.
    Raises StructureError for a malformed or physically impossible structure.
    """
    if method not in METHODS:
        raise ValueError(f"unknown stability method {method!r}; use one of {', '.join(METHODS)}")
    start = time.perf_counter()
    if not isinstance(structure, Structure):
        structure = Structure.load(structure, library=library)
    result = lp_stability(structure, library) if method == "lp" else simulate(structure, library)
    return {
        "stable": bool(result.stable),
        "stability": float(result.stability),
        "falling": [int(i) for i in result.falling],
        "method": method,
        "seconds": time.perf_counter() - start,
    }
