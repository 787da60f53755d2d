"""The abstract relation graph: blocks as nodes, relation instances (binary or n-ary) as hyperedges.

A graph is extracted from boxes by running every classifier of the relation library:

- :func:`graph_from_sketch`: the initial graph G0 of a sketch: its 13 front-view relations and the
  stability patterns its front view shows;
- :func:`graph_from_structure`: all 24 geometric relations and the patterns of a 3D structure.

As a networkx graph (:meth:`RelationGraph.to_networkx`) it is bipartite: block nodes and relation nodes,
each relation node linked to its arguments (edge attributes give the argument position and, for
stability patterns, the tier). JSON and a pydot drawing come with it.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import networkx as nx
import numpy as np
import pydot

from stackitup_drake.relations.geometric import (
    FRONT_VIEW_RELATIONS,
    GEOMETRIC_RELATIONS,
    TABLE,
    PairGeometry,
    X,
    Y,
    Z,
    _clusters_1d,
    extrude_front_view,
    group_holds,
)
from stackitup_drake.relations.patterns import STABILITY_PATTERNS, contact_kinds, support_units
from stackitup_drake.relations.tolerances import EPS_REL, MIN_GRID, MIN_LINE

ALL_RELATIONS = list(GEOMETRIC_RELATIONS) + list(STABILITY_PATTERNS)


@dataclass(frozen=True)
class RelationInstance:
    """One relation r(o_1, ..., o_k; R): its type and argument block ids ("table" for the table).

    Stability patterns also name their tiers: ``base`` and ``top`` (``args`` = base + top)."""

    type: str
    args: tuple
    base: tuple = ()
    top: tuple = ()

    @property
    def is_pattern(self) -> bool:
        return self.type in STABILITY_PATTERNS

    @property
    def blocks(self) -> tuple[int, ...]:
        return tuple(a for a in self.args if a != TABLE)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"type": self.type, "args": list(self.args)}
        if self.is_pattern:
            d["base"], d["top"] = list(self.base), list(self.top)
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RelationInstance:
        args = tuple(a if a == TABLE else int(a) for a in d["args"])
        return cls(d["type"], args, tuple(d.get("base", ())), tuple(d.get("top", ())))


@dataclass
class GraphBlock:
    """A node: a block's id and type; its library size [w, l, h]; its front-view box [x0, z0, x1, z1] in
    metres when it comes from a sketch; whether it is a hidden support."""

    id: int
    type: str
    size: list[float] | None = None
    box_m: list[float] | None = None
    hidden: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "type": self.type, "size": self.size, "box_m": self.box_m, "hidden": self.hidden}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> GraphBlock:
        return cls(int(d["id"]), d["type"], d.get("size"), d.get("box_m"), bool(d.get("hidden", False)))


@dataclass
class RelationGraph:
    blocks: list[GraphBlock]
    relations: list[RelationInstance]
    # Diagnostics the grounding loop reads: blocks resting on nothing, and two-tier units that match no
    # stability pattern (both hint at missing hidden supports).
    unsupported: list[int] = field(default_factory=list)
    unmatched_units: list[dict[str, list[int]]] = field(default_factory=list)

    def of_type(self, name: str) -> list[RelationInstance]:
        return [r for r in self.relations if r.type == name]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.relations:
            out[r.type] = out.get(r.type, 0) + 1
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "blocks": [b.to_dict() for b in self.blocks],
            "relations": [r.to_dict() for r in self.relations],
            "unsupported": list(self.unsupported),
            "unmatched_units": list(self.unmatched_units),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RelationGraph:
        return cls(
            [GraphBlock.from_dict(b) for b in d["blocks"]],
            [RelationInstance.from_dict(r) for r in d["relations"]],
            list(d.get("unsupported", [])),
            list(d.get("unmatched_units", [])),
        )

    def save(self, path: str | Path) -> None:
        from stackitup_drake.io import write_json_atomic

        write_json_atomic(path, self.to_dict())

    @classmethod
    def load(cls, path: str | Path) -> RelationGraph:
        return cls.from_dict(json.loads(Path(path).read_text(encoding="utf-8")))

    def to_networkx(self) -> nx.Graph:
        """Bipartite graph: ("block", id) and ("relation", k) nodes, plus ("table",) if used."""
        g = nx.Graph()
        for b in self.blocks:
            g.add_node(("block", b.id), kind="block", type=b.type, hidden=b.hidden)
        for k, r in enumerate(self.relations):
            node = ("relation", k)
            g.add_node(node, kind="relation", type=r.type)
            for pos, a in enumerate(r.args):
                other = ("table",) if a == TABLE else ("block", a)
                if a == TABLE:
                    g.add_node(other, kind="table")
                tier = "base" if a in r.base else "top" if a in r.top else None
                g.add_edge(node, other, position=pos, tier=tier)
        return g

    def to_pydot(self, colors: dict[str, str] | None = None) -> pydot.Dot:
        """A drawing: blocks as boxes (library colour, hidden ones dashed), binary relations as labelled
        arrows, n-ary relations and stability patterns as small nodes linked to their blocks."""
        dot = pydot.Dot("relations", graph_type="digraph", rankdir="TB", fontname="Helvetica", fontsize="10")
        dot.set_node_defaults(fontname="Helvetica", fontsize="10")
        dot.set_edge_defaults(fontname="Helvetica", fontsize="8")
        colors = colors or {}
        for b in self.blocks:
            dot.add_node(
                pydot.Node(
                    f"b{b.id}",
                    label=f"{b.id}: {b.type}" + (" (hidden)" if b.hidden else ""),
                    shape="box",
                    style="filled,dashed" if b.hidden else "filled",
                    fillcolor=_light(colors.get(b.type, "#dddddd")),
                    color="#2ca02c" if b.hidden else colors.get(b.type, "#555555"),
                    penwidth="2",
                )
            )
        if any(TABLE in r.args for r in self.relations):
            dot.add_node(pydot.Node("table", shape="underline", label="table", width="3"))
        for k, r in enumerate(self.relations):
            names = ["table" if a == TABLE else f"b{a}" for a in r.args]
            if len(r.args) == 2 and not r.is_pattern:
                # Only "above" relations rank the drawing (upper blocks on top, the table at the bottom).
                vertical = r.type.startswith(("supported-by", "vertical-aligned")) or TABLE in r.args
                dot.add_edge(pydot.Edge(names[0], names[1], label=r.type, color="#777777",
                                        constraint="true" if vertical else "false"))
                continue
            rid = f"r{k}"
            dot.add_node(
                pydot.Node(
                    rid,
                    label=r.type,
                    shape="hexagon" if r.is_pattern else "ellipse",
                    style="filled",
                    fillcolor="#fff3c4" if r.is_pattern else "#e8f0ff",
                    fontsize="8",
                )
            )
            for a, name in zip(r.args, names):
                role = "base" if a in r.base else "top" if a in r.top else ""
                dot.add_edge(pydot.Edge(rid, name, label=role, arrowhead="none", style="dotted", constraint="false"))
        return dot

    def write_svg(self, path: str | Path, colors: dict[str, str] | None = None, keep_source: bool = True) -> str:
        """Draw the graph as an SVG at ``path`` and return the layout that drew it.

        Graphviz ``dot`` (2.43 at least) fails on some relation graphs ("in routesplines, illegal values
        of prev 1 and next 1"), so each of :data:`LAYOUTS` is tried in turn. Where none works (or Graphviz
        is missing) this raises :class:`GraphDrawingError`, after writing the drawing's source beside
        ``path`` as NAME.dot when ``keep_source``, to be rendered elsewhere."""
        from stackitup_drake.io import write_bytes_atomic

        path = Path(path)
        source = self.to_pydot(colors).to_string().encode("utf-8")
        failures: dict[str, list[str]] = {}  # reason -> the layouts that failed so
        for name, command in LAYOUTS:
            if shutil.which(command[0]) is None:
                failures.setdefault("not installed", []).append(name)
                continue
            try:
                proc = subprocess.run(command + ["-Tsvg"], input=source, capture_output=True,
                                      timeout=LAYOUT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                failures.setdefault(f"no layout in {LAYOUT_TIMEOUT_S} s", []).append(name)
                continue
            if proc.returncode == 0 and proc.stdout.lstrip().startswith(b"<"):
                write_bytes_atomic(path, proc.stdout)
                return name
            lines = proc.stderr.decode("utf-8", "replace").splitlines()
            errors = [ln.strip().split(" Use one of")[0] for ln in lines
                      if ln.strip().lower().startswith(("error", "format"))]
            failures.setdefault(errors[0] if errors else f"exit status {proc.returncode}", []).append(name)
        if keep_source:
            write_bytes_atomic(path.with_suffix(".dot"), source)
        kept = f"; kept its source as {path.with_suffix('.dot').name}" if keep_source else ""
        reasons = "; ".join(f"{', '.join(names)}: {reason}" for reason, names in failures.items())
        raise GraphDrawingError(f"Graphviz could not draw the graph ({reasons}){kept}")


class GraphDrawingError(RuntimeError):
    """No Graphviz layout could draw a relation graph."""


# Tried in order by RelationGraph.write_svg: the ranked drawing, the same with straight edges (dot's
# spline router is what fails; its polyline mode fails the same way), then force-directed layouts.
LAYOUTS = [
    ("dot", ["dot"]),
    ("dot with straight edges", ["dot", "-Gsplines=line"]),
    ("neato", ["neato", "-Goverlap=false"]),
    ("fdp", ["fdp"]),
]
LAYOUT_TIMEOUT_S = 60


def _light(color: str) -> str:
    """A pale version of '#rrggbb' for node fills (labels stay readable)."""
    rgb = [int(color[i : i + 2], 16) for i in (1, 3, 5)]
    return "#" + "".join(f"{int(255 - (255 - c) * 0.35):02x}" for c in rgb)


# --- extraction ---------------------------------------------------------------------------------------


def _levels(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """Groups of block indices whose bottoms are at one height."""
    if len(lo) == 0:
        return []
    labels = _clusters_1d(lo[:, Z], EPS_REL * float(np.min(hi[:, Z] - lo[:, Z])))
    return [np.flatnonzero(labels == k) for k in range(labels.max() + 1)]


def _line_groups(lo: np.ndarray, hi: np.ndarray, name: str, along: int, across: int) -> list[list[int]]:
    """Maximal runs (in order along the line) of same-level blocks for which relation ``name`` holds."""
    runs: list[list[int]] = []
    c = (lo + hi) / 2
    for level in _levels(lo, hi):
        if len(level) < MIN_LINE:
            continue
        tol = EPS_REL * float(np.min(hi[level, across] - lo[level, across]))
        files = _clusters_1d(c[level, across], tol)
        for k in range(files.max() + 1):
            members = level[files == k]
            members = members[np.argsort(c[members, along])]
            start = 0
            while start + MIN_LINE <= len(members):
                end = start + MIN_LINE
                if not group_holds(name, lo[members[start:end]], hi[members[start:end]]):
                    start += 1
                    continue
                while end < len(members) and group_holds(name, lo[members[start : end + 1]], hi[members[start : end + 1]]):
                    end += 1
                runs.append(members[start:end].tolist())
                start = end - 1  # runs may share their end block
    return runs


def _neighbour_groups(lo: np.ndarray, hi: np.ndarray, g: PairGeometry) -> list[list[int]]:
    """Connected groups of same-level blocks that are side-by-side neighbours along x or y."""
    adj = GEOMETRIC_RELATIONS["left-of"].classifier(g) | GEOMETRIC_RELATIONS["front-of"].classifier(g)
    np.fill_diagonal(adj, False)
    adj = adj | adj.T
    graph = nx.from_numpy_array(adj.astype(int))
    return [sorted(c) for c in nx.connected_components(graph) if len(c) >= MIN_GRID]


def find_relations(
    lo: np.ndarray,
    hi: np.ndarray,
    ids: list[int],
    relation_names: Iterable[str] | None = None,
    patterns: bool = True,
) -> tuple[list[RelationInstance], list, np.ndarray]:
    """Every instance of the named geometric relations (all 24 by default) and, if ``patterns``, every
    stability pattern among boxes (lo, hi). Returns (relations, support units, rests-on-table mask)."""
    lo, hi = np.asarray(lo, dtype=float).reshape(-1, 3), np.asarray(hi, dtype=float).reshape(-1, 3)
    names = list(GEOMETRIC_RELATIONS) if relation_names is None else list(relation_names)
    n = len(lo)
    g = PairGeometry(lo[:, None], hi[:, None], lo[None], hi[None])
    out: list[RelationInstance] = []
    for name in names:
        rel = GEOMETRIC_RELATIONS[name]
        if rel.kind == "pair":
            m = rel.classifier(g)
            np.fill_diagonal(m, False)
            out += [RelationInstance(name, (ids[i], ids[j])) for i, j in zip(*np.nonzero(m))]
        elif rel.kind == "table":
            out += [RelationInstance(name, (ids[i], TABLE)) for i in np.flatnonzero(rel.classifier(lo, hi))]
    units = support_units(lo, hi, contact_kinds(lo, hi)) if n else []
    if "horizontal-aligned-in-a-line" in names:
        out += [RelationInstance("horizontal-aligned-in-a-line", tuple(ids[i] for i in run))
                for run in _line_groups(lo, hi, "horizontal-aligned-in-a-line", X, Y)]
    if "depth-aligned-in-a-line" in names:
        out += [RelationInstance("depth-aligned-in-a-line", tuple(ids[i] for i in run))
                for run in _line_groups(lo, hi, "depth-aligned-in-a-line", Y, X)]
    grid_names = [nm for nm in names if GEOMETRIC_RELATIONS[nm].kind == "group" and "grid" in nm]
    if grid_names:
        candidates = {tuple(c) for c in _neighbour_groups(lo, hi, g)}
        candidates |= {tuple(u.base) for u in units if len(u.base) >= MIN_GRID}
        candidates |= {tuple(u.top) for u in units if len(u.top) >= MIN_GRID}
        for group in sorted(candidates):
            idx = list(group)
            for name in grid_names:
                if group_holds(name, lo[idx], hi[idx]):
                    out.append(RelationInstance(name, tuple(ids[i] for i in idx)))
    if patterns:
        for u in units:
            for name in u.patterns:
                base, top = tuple(ids[i] for i in u.base), tuple(ids[i] for i in u.top)
                out.append(RelationInstance(name, base + top, base, top))
    on_table = np.abs(lo[:, Z]) < EPS_REL * (hi[:, Z] - lo[:, Z]) if n else np.zeros(0, dtype=bool)
    return out, units, on_table


def _graph(blocks: list[GraphBlock], lo, hi, relation_names) -> RelationGraph:
    ids = [b.id for b in blocks]
    relations, units, on_table = find_relations(lo, hi, ids, relation_names)
    resting = np.zeros(len(ids), dtype=bool)
    for u in units:
        resting[u.top] = True
    unsupported = [ids[i] for i in np.flatnonzero(~resting & ~on_table)]
    unmatched = [
        {"base": [ids[i] for i in u.base], "top": [ids[i] for i in u.top]} for u in units if not u.patterns
    ]
    return RelationGraph(blocks, relations, unsupported, unmatched)


def graph_from_front_boxes(blocks: list[GraphBlock], boxes_xz: np.ndarray) -> RelationGraph:
    """G0 from front-view boxes [x0, z0, x1, z1]: the 13 front-view relations and the visible patterns."""
    lo, hi = extrude_front_view(boxes_xz)
    return _graph(blocks, lo, hi, FRONT_VIEW_RELATIONS)


def graph_from_sketch(sketch, library) -> RelationGraph:
    """The abstract relation graph G0 of a read sketch (:class:`stackitup_drake.sketch.Sketch`), read off
    its boxes regularised with the library's true sizes (each block's ``box_m``)."""
    from stackitup_drake.sketch.regularise import decided_pairs, drawing_noise, regularised_sketch_boxes

    snaps: list[dict] = []
    boxes = regularised_sketch_boxes(sketch, library, snaps)
    blocks = [
        GraphBlock(b.id, b.type, list(library[b.type].size) if b.type in library else None,
                   [float(v) for v in boxes[k]])
        for k, b in enumerate(sketch.boxes)
    ]
    graph = graph_from_front_boxes(blocks, boxes)
    # Where the regularisation kept an offset, overhang or gap the drawing shows on purpose (larger than its
    # noise), the paper's looser classifiers may still read an alignment, full support or contact, which the
    # refinement would snap away: those relations follow the regularisation's decision instead.
    decided = decided_pairs(snaps)
    row = {b.id: k for k, b in enumerate(sketch.boxes)}

    def overhangs(top: int, base: int) -> bool:
        a, b = boxes[row[top]], boxes[row[base]]
        if a[2] - a[0] > b[2] - b[0]:
            return False
        return max(b[0] - a[0], a[2] - b[2]) >= drawing_noise(sketch.stroke_m, a[2] - a[0], b[2] - b[0])

    kept = []
    for r in graph.relations:
        pair = tuple(r.args)
        if r.type in _ALIGNMENT and pair in decided["aligned"] and decided["aligned"][pair] != _ALIGNMENT[r.type]:
            a, b = boxes[row[pair[0]]], boxes[row[pair[1]]]
            if abs(_X_OFFSET[_ALIGNMENT[r.type]](a, b)) > 1e-9:  # not made exact: not meant
                continue
        if r.type == "touching-along-x" and frozenset(pair) in decided["gaps"]:
            continue
        contact = (r.top[0], r.base[0]) if r.is_pattern and len(r.top) == len(r.base) == 1 else pair
        if r.type in _OVERHANG_OF and contact in decided["rests"] and overhangs(*contact):
            if _OVERHANG_OF[r.type] is None:
                continue
            r = RelationInstance(_OVERHANG_OF[r.type], r.args, r.base, r.top)
        kept.append(r)
    graph.relations = kept
    return graph


_ALIGNMENT = {"vertical-aligned-centroid": "centre", "vertical-aligned-left": "left", "vertical-aligned-right": "right"}
# A top the paper's classifiers call entirely on its base though it sticks out by more than the drawing's
# noise: no full support (whose refinement would pull it in), and the pattern a cantilever. Not
# supported-by-partially either: its refinement pushes an overhang out past EPS, further than drawn.
_OVERHANG_OF = {
    "supported-by-fully": None,
    "single-block-stack": "cantilever-with-counterbalance",
}
# The x difference each alignment makes zero, on [x0, z0, x1, z1] boxes.
_X_OFFSET = {
    "centre": lambda a, b: (a[0] + a[2] - b[0] - b[2]) / 2,
    "left": lambda a, b: a[0] - b[0],
    "right": lambda a, b: a[2] - b[2],
}


def graph_from_structure(structure) -> RelationGraph:
    """All geometric relations and stability patterns of a 3D structure (:class:`Structure`)."""
    lo, hi = structure.lo_hi()
    blocks = [
        GraphBlock(b.id, b.type, [float(v) for v in b.size], [float(lo[k, X]), float(lo[k, Z]), float(hi[k, X]), float(hi[k, Z])], b.hidden)
        for k, b in enumerate(structure.blocks)
    ]
    return _graph(blocks, lo, hi, None)


def front_view_relations(boxes_xz: np.ndarray, ids: list[int] | None = None) -> set[tuple]:
    """The set of (relation, args) front-view relation instances among [x0, z0, x1, z1] boxes (any unit:
    x right, z up). The basis of the resemblance metric."""
    ids = list(range(len(boxes_xz))) if ids is None else list(ids)
    lo, hi = extrude_front_view(boxes_xz)
    relations, _, _ = find_relations(lo, hi, ids, FRONT_VIEW_RELATIONS, patterns=False)
    return {(r.type, r.args) for r in relations}


__all__ = [
    "ALL_RELATIONS",
    "GraphBlock",
    "GraphDrawingError",
    "RelationGraph",
    "RelationInstance",
    "find_relations",
    "front_view_relations",
    "graph_from_front_boxes",
    "graph_from_sketch",
    "graph_from_structure",
]
