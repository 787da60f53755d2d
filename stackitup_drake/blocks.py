"""Block types, block libraries and structures, with validated JSON input and output.

A library file looks like::

    {"name": "toy-blocks", "units": "m",
     "types": {"cube_s": {"size": [0.03, 0.03, 0.03], "color": "#e6194b", "mass": 0.03}, ...}}

``size`` is [w, l, h]: w along x (the sketch's horizontal), l along y (depth, away from the viewer),
h along z (up). Only metres are accepted as units; every length inside the package is in metres.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from stackitup_drake.errors import LibraryError, StructureError
from stackitup_drake.io import read_json

_COLOR_RE = re.compile(r"^#[0-9a-fA-F]{6}$")
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")
DEFAULT_LIBRARY_RESOURCE = "default_library.json"
X, Y, Z = 0, 1, 2  # axis indices: x right (the sketch's horizontal), y away from the viewer, z up


@dataclass(frozen=True)
class BlockType:
    """One kind of block: its name, size [w, l, h] in metres, outline colour and mass."""

    name: str
    size: tuple[float, float, float]
    color: str
    mass: float

    @property
    def rgb(self) -> tuple[int, int, int]:
        """The colour as 0..255 integers (red, green, blue)."""
        return tuple(int(self.color[i : i + 2], 16) for i in (1, 3, 5))  # type: ignore[return-value]

    def to_dict(self) -> dict[str, Any]:
        return {"size": list(self.size), "color": self.color, "mass": self.mass}


@dataclass(frozen=True)
class BlockLibrary:
    """The block types available for a structure, keyed by name (in file order)."""

    name: str
    types: dict[str, BlockType]
    units: str = "m"
    source: str = "<memory>"

    def __getitem__(self, name: str) -> BlockType:
        try:
            return self.types[name]
        except KeyError:
            raise LibraryError(f"{self.source}: no block type named {name!r} (have: {', '.join(self.types)})") from None

    def __contains__(self, name: object) -> bool:
        return name in self.types

    def __iter__(self):
        return iter(self.types.values())

    def __len__(self) -> int:
        return len(self.types)

    @property
    def names(self) -> list[str]:
        return list(self.types)

    def sizes(self) -> np.ndarray:
        """(T, 3) array of [w, l, h] in library order."""
        return np.array([t.size for t in self.types.values()], dtype=float)

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "units": self.units, "types": {n: t.to_dict() for n, t in self.types.items()}}

    @classmethod
    def from_dict(cls, data: Any, source: str = "<memory>") -> BlockLibrary:
        """Validate a parsed library; every problem names the source and the field."""

        def fail(field_name: str, problem: str) -> None:
            raise LibraryError(f"{source}: {field_name}: {problem}")

        if not isinstance(data, dict):
            fail("(top level)", "must be a JSON object with 'name', 'units' and 'types'")
        for key in ("name", "units", "types"):
            if key not in data:
                fail(key, "missing")
        name = data["name"]
        if not isinstance(name, str) or not name.strip():
            fail("name", "must be a non-empty string")
        if data["units"] != "m":
            fail("units", f"unknown units {data['units']!r}; only 'm' (metres) is supported")
        raw_types = data["types"]
        if not isinstance(raw_types, dict) or not raw_types:
            fail("types", "must be a non-empty object mapping type names to {size, color, mass}")
        types: dict[str, BlockType] = {}
        colors: dict[str, str] = {}
        for type_name, spec in raw_types.items():
            where = f"types.{type_name}"
            if not _NAME_RE.match(type_name):
                fail(where, "type names may use letters, digits, '_', '-' and '.' only")
            if not isinstance(spec, dict):
                fail(where, "must be an object with 'size', 'color' and 'mass'")
            for key in ("size", "color", "mass"):
                if key not in spec:
                    fail(f"{where}.{key}", "missing")
            size = spec["size"]
            if (
                not isinstance(size, list)
                or len(size) != 3
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in size)
            ):
                fail(f"{where}.size", "must be a list of three numbers [w, l, h] in metres")
            if not all(math.isfinite(v) and v > 0 for v in size):
                fail(f"{where}.size", f"sizes must be positive, got {size}")
            if max(size) > 5.0:
                fail(f"{where}.size", f"{size} is larger than 5 m; sizes are in metres")
            color = spec["color"]
            if not isinstance(color, str) or not _COLOR_RE.match(color):
                fail(f"{where}.color", f"must look like '#rrggbb', got {color!r}")
            color = color.lower()
            if color in colors:
                fail(f"{where}.color", f"{color} is already the colour of type {colors[color]!r}")
            colors[color] = type_name
            mass = spec["mass"]
            if not isinstance(mass, (int, float)) or isinstance(mass, bool) or not math.isfinite(mass) or mass <= 0:
                fail(f"{where}.mass", f"must be a positive number of kilograms, got {mass!r}")
            types[type_name] = BlockType(type_name, tuple(float(v) for v in size), color, float(mass))
        return cls(name=name, types=types, units="m", source=source)

    @classmethod
    def load(cls, path: str | Path) -> BlockLibrary:
        """Read and validate a library JSON file."""
        return cls.from_dict(read_json(path, LibraryError), source=str(path))

    @classmethod
    def default(cls) -> BlockLibrary:
        """The library shipped with the package: graspable toy blocks."""
        ref = resources.files("stackitup_drake").joinpath("data", DEFAULT_LIBRARY_RESOURCE)
        data = json.loads(ref.read_text(encoding="utf-8"))
        return cls.from_dict(data, source=f"<default library {data.get('name')}>")

    @classmethod
    def resolve(cls, path: str | Path | None) -> BlockLibrary:
        """The library at ``path``, or the default one when ``path`` is None."""
        return cls.default() if path is None else cls.load(path)


@dataclass
class Block:
    """A block placed in the structure frame: centroid position in metres, axis-aligned."""

    id: int
    type: str
    size: np.ndarray
    position: np.ndarray
    hidden: bool = False
    sketch_box: list[float] | None = None

    def __post_init__(self) -> None:
        self.size = np.asarray(self.size, dtype=float).reshape(3)
        self.position = np.asarray(self.position, dtype=float).reshape(3)

    @property
    def lo(self) -> np.ndarray:
        return self.position - self.size / 2

    @property
    def hi(self) -> np.ndarray:
        return self.position + self.size / 2

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": int(self.id),
            "type": self.type,
            "size": [round(float(v), 6) for v in self.size],
            "position": [round(float(v), 6) for v in self.position],
            "hidden": bool(self.hidden),
            "sketch_box": None if self.sketch_box is None else [float(v) for v in self.sketch_box],
        }


@dataclass
class Structure:
    """A set of axis-aligned blocks on a table (table top at z = 0)."""

    blocks: list[Block] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.blocks)

    @property
    def ids(self) -> list[int]:
        return [b.id for b in self.blocks]

    def lo_hi(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) arrays of the blocks' lower and upper corners."""
        if not self.blocks:
            return np.zeros((0, 3)), np.zeros((0, 3))
        pos = np.array([b.position for b in self.blocks])
        size = np.array([b.size for b in self.blocks])
        return pos - size / 2, pos + size / 2

    def to_dict(self) -> dict[str, Any]:
        return {"blocks": [b.to_dict() for b in self.blocks]}

    @classmethod
    def from_dict(cls, data: Any, source: str = "<memory>", library: BlockLibrary | None = None) -> Structure:
        """Validate the ``blocks`` list of a structure file (ids, sizes, finite positions)."""

        def fail(where: str, problem: str) -> None:
            raise StructureError(f"{source}: {where}: {problem}")

        if not isinstance(data, dict) or not isinstance(data.get("blocks"), list):
            fail("blocks", "missing: a structure file is a JSON object with a 'blocks' list")
        blocks: list[Block] = []
        seen: set[int] = set()
        for k, raw in enumerate(data["blocks"]):
            where = f"blocks[{k}]"
            if not isinstance(raw, dict):
                fail(where, "must be an object")
            bid = raw.get("id", k)
            if not isinstance(bid, int) or isinstance(bid, bool):
                fail(f"{where}.id", f"must be an integer, got {bid!r}")
            if bid in seen:
                fail(f"{where}.id", f"duplicate id {bid}")
            seen.add(bid)
            btype = raw.get("type")
            if not isinstance(btype, str):
                fail(f"{where}.type", "missing or not a string")
            size = raw.get("size")
            if size is None and library is not None and btype in library:
                size = list(library[btype].size)
            for key, value in (("size", size), ("position", raw.get("position"))):
                if (
                    not isinstance(value, list)
                    or len(value) != 3
                    or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
                ):
                    fail(f"{where}.{key}", "must be a list of three numbers")
                if not all(math.isfinite(v) for v in value):
                    fail(f"{where}.{key}", f"must be finite, got {value}")
            if not all(v > 0 for v in size):
                fail(f"{where}.size", f"sizes must be positive, got {size}")
            blocks.append(
                Block(
                    id=bid,
                    type=btype,
                    size=size,
                    position=raw["position"],
                    hidden=bool(raw.get("hidden", False)),
                    sketch_box=raw.get("sketch_box"),
                )
            )
        return cls(blocks)

    @classmethod
    def load(cls, path: str | Path, library: BlockLibrary | None = None) -> Structure:
        return cls.from_dict(read_json(path, StructureError), source=str(path), library=library)
