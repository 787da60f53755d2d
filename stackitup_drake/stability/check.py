"""One entry point for both judges, returning plain JSON-ready data (the CLI's `stackitup check`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import simulate, strict_check

METHODS = ("lp", "sim", "strict")


def check_structure(
    structure: Structure | str | Path, library: BlockLibrary | None = None, method: str = "lp"
) -> dict[str, Any]:
    """Judge a structure (or a structure file) with the LP ("lp"), the Drake simulation ("sim") or the
    strict final check that `build` reports ("strict": stability.sim.strict_check, 0.25 ms step, 3 s, every
    block within 1 cm and 5 degrees throughout, stopped early only where it certainly stands).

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
    judges = {"lp": lp_stability, "sim": simulate, "strict": strict_check}
    result = judges[method](structure, library)
    return {
        "stable": bool(result.stable),
        "stability": float(result.stability),
        "falling": [int(i) for i in result.falling],
        "method": method,
        "seconds": time.perf_counter() - start,
    }
