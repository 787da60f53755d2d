"""The paper's two metrics: resemblance to the sketch and physical stability.

- :func:`resemblance`: the fraction of the sketch's front-view relations that also hold in the front
  view of the generated structure (its visible blocks, matched to the sketch's boxes by id). Both front
  views are read in the same frame: x from the centre of the drawing's extent, z up from its bottom, so
  a structure built elsewhere on the table is not penalised for where it stands.
- :func:`stability_score`: the fraction of blocks that stay in place in the Drake simulation.
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.relations import front_view_boxes, front_view_relations
from stackitup_drake.stability.sim import DEFAULT_SETTINGS, SimSettings, simulate

__all__ = ["resemblance", "stability_score", "centred_front_view"]


def centred_front_view(boxes_xz: np.ndarray) -> np.ndarray:
    """[x0, z0, x1, z1] boxes shifted so the drawing's x extent is centred on 0 and its bottom is z = 0."""
    b = np.asarray(boxes_xz, dtype=float).reshape(-1, 4).copy()
    if len(b):
        b[:, [0, 2]] -= (b[:, 0].min() + b[:, 2].max()) / 2
        b[:, [1, 3]] -= b[:, 1].min()
    return b


def resemblance(sketch_boxes_xz: np.ndarray, sketch_ids: list[int], structure: Structure) -> float:
    """Fraction of the front-view relations among the sketch's boxes ([x0, z0, x1, z1], any unit, z up)
    that hold among the structure's blocks with the same ids. 1.0 when the sketch has no relation. A
    relation of a block the structure lacks (one the build left out because it fell) does not hold."""
    want = front_view_relations(centred_front_view(sketch_boxes_xz), list(sketch_ids))
    if not want:
        return 1.0
    by_id = {b.id: b for b in structure.blocks}
    present = [i for i in sketch_ids if i in by_id]
    if not present:
        return 0.0
    lo, hi = Structure([by_id[i] for i in present]).lo_hi()
    got = front_view_relations(centred_front_view(front_view_boxes(lo, hi)), present)
    return len(want & got) / len(want)


def stability_score(
    structure: Structure, library: BlockLibrary | None = None, settings: SimSettings = DEFAULT_SETTINGS
) -> float:
    """Physical stability: the fraction of blocks that stay in place when the structure is simulated."""
    return simulate(structure, library, settings).stability
