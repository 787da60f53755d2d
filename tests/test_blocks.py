"""Block libraries: the shipped default, and a clear one-line error for every kind of bad file."""

import json
import subprocess
import sys

import pytest

from stackitup_drake import BlockLibrary, LibraryError, Structure, StructureError

GOOD = {"name": "t", "units": "m", "types": {"a": {"size": [0.03, 0.03, 0.03], "color": "#ff0000", "mass": 0.03}}}


def test_default_library_is_graspable_toy_blocks_with_distinct_colours():
    lib = BlockLibrary.default()
    assert len(lib) >= 5
    for t in lib:
        assert min(t.size[0], t.size[1]) <= 0.075, f"{t.name} cannot be held by the Franka Hand"
        assert t.mass > 0
    assert len({t.color for t in lib}) == len(lib)


def test_library_dict_round_trip():
    lib = BlockLibrary.default()
    assert "cube_s" in lib and lib["cube_s"].size == (0.03, 0.03, 0.03)
    back = BlockLibrary.from_dict(lib.to_dict())
    assert back.types == lib.types


def _bad(**changes):
    data = json.loads(json.dumps(GOOD))
    for path, value in changes.items():
        keys = path.split("__")
        target = data
        for k in keys[:-1]:
            target = target[k]
        if value is KeyError:
            del target[keys[-1]]
        else:
            target[keys[-1]] = value
    return data


BAD = [
    (_bad(name=KeyError), "name: missing"),
    (_bad(types__a__size=KeyError), "types.a.size: missing"),
    (_bad(types__a__size=[0.03, 0, 0.03]), "types.a.size: sizes must be positive"),
    (_bad(types__a__size=[0.03, 0.03]), "types.a.size: must be a list of three numbers"),
    (_bad(types__a__size=[30, 30, 30]), "larger than 5 m"),
    (_bad(types__a__color="red"), "types.a.color: must look like '#rrggbb'"),
    (_bad(types__a__mass=-1), "types.a.mass: must be a positive number"),
    (_bad(units="mm"), "units: unknown units 'mm'"),
    (_bad(types={}), "types: must be a non-empty object"),
    ([1, 2], "(top level)"),
]


@pytest.mark.parametrize("data,message", BAD, ids=[m for _, m in BAD])
def test_bad_library_names_the_file_and_field(tmp_path, data, message):
    path = tmp_path / "lib.json"
    path.write_text(json.dumps(data))
    with pytest.raises(LibraryError) as info:
        BlockLibrary.load(path)
    assert str(path) in str(info.value) and message in str(info.value)
    assert "\n" not in str(info.value)


def test_duplicate_colours_and_non_json_and_missing_file(tmp_path):
    data = json.loads(json.dumps(GOOD))
    data["types"]["b"] = dict(data["types"]["a"], color="#FF0000")
    (tmp_path / "dup.json").write_text(json.dumps(data))
    with pytest.raises(LibraryError, match=r"types\.b\.color: #ff0000 is already the colour of type 'a'"):
        BlockLibrary.load(tmp_path / "dup.json")
    (tmp_path / "x.json").write_text("{not json")
    with pytest.raises(LibraryError, match="not valid JSON"):
        BlockLibrary.load(tmp_path / "x.json")
    with pytest.raises(LibraryError, match="no such file"):
        BlockLibrary.load(tmp_path / "missing.json")


def test_cli_reports_a_bad_library_in_one_line_and_exits_non_zero(tmp_path):
    path = tmp_path / "lib.json"
    path.write_text(json.dumps(_bad(types__a__color="#12345")))
    proc = subprocess.run(
        [sys.executable, "-m", "stackitup_drake.cli", "parse", "--library", str(path), "--out", str(tmp_path / "o")],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "types.a.color" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o" / "sketch.json").exists()


def test_structure_round_trip_and_validation():
    s = Structure.from_dict({"blocks": [{"id": 3, "type": "a", "size": [0.1, 0.1, 0.1], "position": [0, 0, 0.05]}]})
    assert s.to_dict()["blocks"][0]["position"] == [0.0, 0.0, 0.05]
    with pytest.raises(StructureError, match="duplicate id"):
        Structure.from_dict({"blocks": [{"id": 1, "type": "a", "size": [1, 1, 1], "position": [0, 0, 0]}] * 2})
    with pytest.raises(StructureError, match="must be finite"):
        Structure.from_dict({"blocks": [{"id": 1, "type": "a", "size": [1, 1, 1], "position": [0, float("nan"), 0]}]})
