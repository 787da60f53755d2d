"""The paper's evaluation metrics. Resemblance (the fraction of the sketch's geometric relations that the
structure's front view keeps) needs the relation library and is not here yet."""

from __future__ import annotations

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.stability.sim import DEFAULT_SETTINGS, SimSettings, simulate


def stability_score(
    structure: Structure, library: BlockLibrary | None = None, settings: SimSettings = DEFAULT_SETTINGS
) -> float:
    """Physical stability: the fraction of blocks that stay in place when the structure is simulated."""
    return simulate(structure, library, settings).stability
