"""The paper's metrics on real structures."""

import numpy as np

from stackitup_drake import Block, Structure
from stackitup_drake.metrics import resemblance

BRIDGE = np.array([[-0.075, 0, -0.045, 0.1], [0.045, 0, 0.075, 0.1], [-0.09, 0.1, 0.09, 0.12]])
SIZES = [(0.03, 0.03, 0.1), (0.03, 0.03, 0.1), (0.18, 0.05, 0.02)]


def _structure(boxes, dx=0.0, ys=(0, 0, 0)):
    return Structure([
        Block(i, "b", s, [(b[0] + b[2]) / 2 + dx, y, (b[1] + b[3]) / 2]) for i, (b, s, y) in enumerate(zip(boxes, SIZES, ys))
    ])


def test_a_faithful_structure_resembles_its_sketch_fully_wherever_it_stands():
    assert resemblance(BRIDGE, [0, 1, 2], _structure(BRIDGE)) == 1.0
    assert resemblance(BRIDGE, [0, 1, 2], _structure(BRIDGE, dx=0.1, ys=(0.01, -0.01, 0))) == 1.0


def test_a_changed_structure_loses_the_relations_it_breaks():
    moved = BRIDGE.copy()
    moved[2] += [0.06, 0.05, 0.06, 0.05]  # the board lifted off its pillars and shifted
    r = resemblance(BRIDGE, [0, 1, 2], _structure(moved))
    assert 0 < r < 1
