"""``project/schema.py`` held to pydantic: the same schema (``project/model.py``'s own source, run
once on each engine) given the same hostile values must accept and refuse the same documents,
with the same error types, places and wording, and dump the same data (the forecast's cache keys
hash ``model_dump(mode="json")``)."""

from __future__ import annotations

import copy
import importlib.util
import math
import sys
import tomllib
from datetime import UTC, datetime, timedelta, timezone
from pathlib import Path

import pydantic
import pytest

from geoloc_studio.project import model as ours
from geoloc_studio.project import schema
from geoloc_studio.project.project import _submodel

MODEL_SOURCE = Path(ours.__file__).read_text(encoding="utf-8")
SAMPLE = Path(__file__).resolve().parent.parent / "sample_projects" / "urban_canyon" / "project.toml"


def _pydantic_model():
    """model.py's classes built by pydantic: its source with only the import of the engine swapped."""
    engine_import = MODEL_SOURCE[MODEL_SOURCE.index("from geoloc_studio.project.schema import"):]
    engine_import = engine_import[:engine_import.index(")") + 1]
    source = MODEL_SOURCE.replace(engine_import, "from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, "
                                                 "field_validator, model_validator")
    assert source != MODEL_SOURCE
    spec = importlib.util.spec_from_loader("model_on_pydantic", loader=None)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (pydantic resolves the annotations in the module's namespace)
    exec(compile(source, "model_on_pydantic.py", "exec"), module.__dict__)
    return module


theirs = _pydantic_model()

# What a hand-edited file or a typed-in field can hold instead of the right value.
HOSTILE = [
    None, True, False, 0, 1, -1, 4, 7, 300, 2.5, 5.0, -2.0, 1e9, math.inf, -math.inf, math.nan,
    "", " ", "5", " 4 ", "2.5", "3.0", "abc", "yes", "off", "inf", "gps", "visual", "manual", "done",
    "seg-x", "a--b", "../up", "tab\there", "bell\x07", "maps/seg-001", "EPSG:27700",
    "2022-02-04T06:00:00Z", "2022-02-04T08:00:00+02:00", "2022-02-04 06:00", "2022-02-04", "2022-13-45T00:00:00Z",
    datetime(2022, 2, 4, 7, tzinfo=UTC), datetime(2022, 2, 4, 7), datetime(2022, 2, 4, 9, tzinfo=timezone(timedelta(hours=2))),
    1643954400, [], ["gps"], ["gps", "gps"], ["gps", "mars"], [1, 2], [0.0, 0.0, 10.0, 10.0], [10.0, 0.0, 0.0, 10.0],
    ["a", ""], {}, {"image": "/cam"}, {"lidar": "/x"}, {"k": 1, "s": "x", "f": 1.5}, {"k": [1]},
]


def _base_doc() -> dict:
    doc = tomllib.loads(SAMPLE.read_text(encoding="utf-8"))
    doc["network"] = {"path": "roads.gpkg", "tile_m": 500.0}
    doc["region"] = {"bbox": [0.0, 0.0, 100.0, 100.0]}
    doc["map_builds"] = [{"segment_id": "seg-001", "drive": "clip_foxglove", "status": "done",
                          "map_pack": "maps/seg-001", "stats": {"frames": 70, "error_m": 0.04, "note": "ok"}}]
    return doc


def _paths(model: type, prefix: tuple = ()) -> list[tuple]:
    """Every field's place in a document, through the sub-models (lists by their first item)."""
    out = []
    for name, info in model.model_fields.items():
        out.append((*prefix, name))
        sub = _submodel(info.annotation)
        if sub is not None:
            is_list = getattr(info.annotation, "__origin__", None) is list
            out += _paths(sub, (*prefix, name, 0) if is_list else (*prefix, name))
    return out


def _parent(doc: dict, path: tuple) -> dict | None:
    """The table that holds ``path``'s last key, None where the document has no such table."""
    node = doc
    for part in path[:-1]:
        try:
            node = node[part]
        except (KeyError, IndexError, TypeError):
            return None
    return node if isinstance(node, dict) else None


def _set(doc: dict, path: tuple, value) -> bool:
    parent = _parent(doc, path)
    if parent is not None:
        parent[path[-1]] = value
    return parent is not None


def _outcome(module, doc: dict):
    ctx = {module.CRS_LATER: True}
    try:
        m = module.ProjectModel.model_validate(doc, context=ctx)
    except (pydantic.ValidationError, schema.ValidationError) as exc:
        return "error", [_error(e) for e in exc.errors()]
    return "ok", (m.model_dump(mode="json"), m.model_dump(mode="python", exclude_none=True, exclude_unset=True))


def _error(e: dict) -> tuple:
    msg = e["msg"]
    if e["type"] == "datetime_from_date_parsing":  # the reason after the comma is the parser's own
        msg = msg.split(",")[0]
    return e["type"], tuple(e["loc"]), msg


def _same(a, b) -> bool:
    """Equal, nan equal to nan (a hostile value may come back as itself)."""
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b and type(a) is type(b)


def test_every_field_given_every_hostile_value_validates_as_pydantic_does():
    base = _base_doc()
    assert _outcome(ours, base)[0] == "ok"
    paths = _paths(ours.ProjectModel)
    assert len(paths) >= 60  # every field of every sub-model, not only the sample's keys
    compared = refused = 0
    for path in paths:
        for value in HOSTILE:
            doc = copy.deepcopy(base)
            if not _set(doc, path, copy.deepcopy(value)):
                continue
            a, b = _outcome(ours, doc), _outcome(theirs, copy.deepcopy(doc))
            assert a[0] == b[0], (path, value, a, b)
            assert _same(a[1], b[1]), (path, value, a[1], b[1])
            compared += 1
            refused += a[0] == "error"
    assert compared > 3000 and 0.4 < refused / compared < 0.95, (compared, refused)


@pytest.mark.parametrize("change", ["missing", "unknown", "wrong table"])
def test_missing_unknown_and_misplaced_keys_are_reported_alike(change):
    for path in _paths(ours.ProjectModel):
        doc = _base_doc()
        if change == "missing":
            parent = _parent(doc, path)
            if parent is None or path[-1] not in parent:
                continue
            del parent[path[-1]]
        elif change == "unknown":
            if not _set(doc, (*path[:-1], "margn_m"), 1.0):
                continue
        elif not _set(doc, path, {"path": "x"}):
            continue
        a, b = _outcome(ours, doc), _outcome(theirs, copy.deepcopy(doc))
        assert a[0] == b[0] and _same(a[1], b[1]), (change, path, a, b)


@pytest.mark.parametrize("field", list(ours.ForecastSettings.model_fields))
def test_typed_in_settings_coerce_and_fail_as_pydantic_does(field):
    """The settings form validates the text a user typed (as ``parse_value`` leaves it)."""
    texts = ["1.5", " 4 ", "5", "0", "-3", "abc", "", "1e3", "2022-02-04T07:00:00Z", "2022-02-04T07:00", "gps",
             "single", ["gps", "galileo"], ["qzss"], "true"]
    for text in texts:
        results = []
        for module in (ours, theirs):
            data = module.ForecastSettings().model_dump()
            data[field] = text
            try:
                results.append(("ok", module.ForecastSettings.model_validate(data).model_dump(mode="json")))
            except (pydantic.ValidationError, schema.ValidationError) as exc:
                results.append(("error", [_error(e) for e in exc.errors()]))
        assert _same(results[0], results[1]), (field, text, results)


def test_assignment_copy_and_unset_fields_behave_as_pydantic_does():
    for module in (ours, theirs):
        s = module.ForecastSettings(max_pdop=5)
        assert s.model_dump(exclude_unset=True) == {"max_pdop": 5.0}
        s.min_satellites = "6"
        assert s.min_satellites == 6 and s.model_fields_set == {"max_pdop", "min_satellites"}
        with pytest.raises(ValueError, match="must be >= 4"):
            s.min_satellites = 3
        assert s.min_satellites == 6
        with pytest.raises(ValueError, match="must be after start_utc"):
            s.end_utc = s.start_utc  # the whole record's rule runs on assignment too
        # pydantic keeps the value its record rule refused; ours puts the old one back, so that
        # a refused edit never leaves an invalid record behind
        assert (s.end_utc > s.start_utc) is (module is ours)
        s.end_utc = s.start_utc + timedelta(hours=1)
        c = s.model_copy(update={"step_s": 60})
        assert c.step_s == 60 and c.model_fields_set == {"max_pdop", "min_satellites", "end_utc", "step_s"}
        assert s.step_s == 300
        assert c != s and c.model_copy(update={"step_s": 300}) == s
        deep = s.model_copy(deep=True)
        deep.constellations.append("qzss")
        assert s.constellations == ["gps", "galileo", "glonass", "beidou"]
        with pytest.raises(ValueError, match="no_such_attribute"):
            s.not_a_setting = 1


def test_records_survive_pickle_and_deepcopy():
    """The scale runs send settings to Dask workers (pickle); the app deep-copies projects."""
    import pickle

    project = ours.ProjectModel.model_validate(_base_doc(), context={ours.CRS_LATER: True})
    for clone in (pickle.loads(pickle.dumps(project)), copy.deepcopy(project)):
        assert clone == project and clone is not project
        assert clone.model_dump(exclude_unset=True) == project.model_dump(exclude_unset=True)
        clone.forecast.step_s = 600  # still validated
        with pytest.raises(schema.ValidationError) as refused:
            clone.forecast.step_s = -1
    # (the error too: one raised in a Dask worker comes back pickled)
    again = pickle.loads(pickle.dumps(refused.value))
    assert again.errors() == refused.value.errors() and str(again) == str(refused.value)


def test_the_engine_refuses_what_it_does_not_implement():
    with pytest.raises(TypeError, match="only 'after'"):
        schema.model_validator(mode="before")
    with pytest.raises(TypeError, match="unsupported model options"):
        schema.ConfigDict(frozen=True)

    class Odd(schema.BaseModel):
        when: complex = 1j

    with pytest.raises(TypeError, match="unsupported field type"):
        Odd()
