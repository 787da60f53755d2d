"""stackitup-drake: from a rough front-view sketch to a stable 3D block structure built by a simulated FR3."""

from stackitup_drake.blocks import Block, BlockLibrary, BlockType, Structure
from stackitup_drake.errors import LibraryError, SketchError, StackitupError, StructureError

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
