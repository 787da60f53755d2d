"""The abstract relation library: 24 geometric relations, 10 stability patterns, and the relation graph."""

from stackitup_drake.relations.geometric import (
    DEPTH_RELATIONS,
    FRONT_VIEW_RELATIONS,
    GEOMETRIC_RELATIONS,
    TABLE,
    extrude_front_view,
    front_view_boxes,
    group_holds,
    pair_holds,
    pair_matrix,
    relation_holds,
    table_holds,
)
from stackitup_drake.relations.graph import (
    ALL_RELATIONS,
    GraphBlock,
    RelationGraph,
    RelationInstance,
    find_relations,
    front_view_relations,
    graph_from_front_boxes,
    graph_from_sketch,
    graph_from_structure,
)
from stackitup_drake.relations.patterns import STABILITY_PATTERNS, pattern_holds, support_units

__all__ = [
    "ALL_RELATIONS",
    "DEPTH_RELATIONS",
    "FRONT_VIEW_RELATIONS",
    "GEOMETRIC_RELATIONS",
    "STABILITY_PATTERNS",
    "TABLE",
    "GraphBlock",
    "RelationGraph",
    "RelationInstance",
    "extrude_front_view",
    "find_relations",
    "front_view_boxes",
    "front_view_relations",
    "graph_from_front_boxes",
    "graph_from_sketch",
    "graph_from_structure",
    "group_holds",
    "pair_holds",
    "pair_matrix",
    "pattern_holds",
    "relation_holds",
    "support_units",
    "table_holds",
]
