"""stackitup-drake: from a rough front-view sketch to a stable 3D block structure built by a simulated FR3."""

import os as _os

# The diffusion sampling runs thousands of small torch operations on two threads (defaults.SAMPLING_THREADS).
# An OpenMP thread that spins while it waits keeps a core that the other thread, or any other work on a busy
# machine, needs: the same grounding then takes 5-30x longer (docs/benchmarks.md, "Build speed"). Threads
# that sleep while they wait change no result (the same threads split the same work). Effective where torch
# is imported after this package; a value already set is kept.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from stackitup_drake.blocks import Block, BlockLibrary, BlockType, Structure  # noqa: E402
from stackitup_drake.errors import LibraryError, SketchError, StackitupError, StructureError  # noqa: E402

__all__ = [
    "Block",
    "BlockLibrary",
    "BlockType",
    "LibraryError",
    "SketchError",
    "StackitupError",
    "Structure",
    "StructureError",
]
__version__ = "0.1.0"
