"""The one JSON reader and field validator (core.io.reader, core.io.fields): hostile files get one
line naming the file and what to change, unknown fields inside objects are refused with the closest
known name, top-level ones kept, and every known field is documented."""

import json
import os
import pathlib
import re
import warnings

import pytest

from domino_grid.core.errors import InputError, InputWarning
from domino_grid.core.io import survey as survey_io
from domino_grid.core.io.fields import CLOSED, KNOWN_FIELDS
from domino_grid.core.io.reader import MAX_JSON_DEPTH, json_depth, read_json_file
from domino_grid.core.plan.site import load_site, site_to_dict
from domino_grid.core.sim.sample_site import sample_site

DOCS = pathlib.Path(__file__).resolve().parents[2] / "docs" / "file_format.md"


def _doc_survey() -> dict:
    m = re.search(r"<!-- example:survey -->\s*```json\n(.*?)```", DOCS.read_text(), re.S)
    return json.loads(m.group(1))


def _site() -> dict:
    return json.loads(json.dumps(site_to_dict(sample_site(with_floorplan=False))))


def _refused(path, loader=read_json_file) -> str:
    with pytest.raises(InputError) as e:
        loader(path)
    msg = str(e.value)
    assert "\n" not in msg and str(path) in msg
    return msg


@pytest.mark.parametrize(
    "encode,hint",
    [
        (lambda t: t.encode("utf-16"), "UTF-16"),
        (lambda t: t.encode("utf-16-le"), "UTF-16"),
        (lambda t: t.encode("utf-32"), "UTF-32"),
        (lambda t: t.encode("latin-1"), "line 1, column 26"),
    ],
)
def test_encodings_other_than_utf8_are_named(tmp_path, encode, hint):
    p = tmp_path / "site.json"
    p.write_bytes(encode('{"format": "x", "n": "caf\u00e9"}'))
    msg = _refused(p)
    assert hint in msg and "UTF-8" in msg


def test_utf8_byte_order_mark_is_accepted(tmp_path):
    p = tmp_path / "s.json"
    p.write_bytes(b"\xef\xbb\xbf" + b'{"a": 1}')
    assert read_json_file(p) == {"a": 1}


def test_deep_nesting_is_refused_without_recursion(tmp_path):
    p = tmp_path / "deep.json"
    p.write_text('{"a": ' + "[" * 100_000 + "]" * 100_000 + "}")
    assert "nested 100001 deep" in _refused(p)
    assert json_depth(b'{"s": "[[[[[[[[[[[[[[[[[\\"[[["}') == 1  # brackets inside strings do not count
    ok = tmp_path / "ok.json"
    ok.write_text('{"a": ' + "[" * (MAX_JSON_DEPTH - 1) + "]" * (MAX_JSON_DEPTH - 1) + "}")
    assert read_json_file(ok)


def test_duplicate_keys_are_refused_with_their_place(tmp_path):
    p = tmp_path / "dup.json"
    p.write_text('{"format": "domino-survey/1",\n "cameras": [\n  {"name": "a", "step": 0, "name": "b"}]}')
    msg = _refused(p)
    assert "'name' appears twice" in msg and "line 3, column 3" in msg


@pytest.mark.parametrize(
    "text,hint",
    [
        ("[1, 2]", "must be a JSON object"),
        ('{"a": ' + "1" * 5000 + "}", "cannot read a value"),
        ('{"a": 1,}', "not valid JSON (invalid JSON at line 1"),
        ("", "not valid JSON"),
    ],
)
def test_invalid_json(tmp_path, text, hint):
    p = tmp_path / "x.json"
    p.write_text(text)
    assert hint in _refused(p)


def test_special_files_answer_at_once(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    assert "pipe" in _refused(fifo)
    assert "device" in _refused(pathlib.Path("/dev/zero"))
    loop = tmp_path / "loop.json"
    os.symlink(loop, loop)
    assert "symbolic link loop" in _refused(loop)
    assert "folder" in _refused(tmp_path)
    assert "not found" in _refused(tmp_path / "missing.json")


def test_huge_file_refused_before_reading(tmp_path, monkeypatch):
    from domino_grid.core.io import reader

    p = tmp_path / "big.json"
    with open(p, "wb") as fh:  # sparse: 300 MB declared, nothing on disk
        fh.truncate(300 * 1024 * 1024)
    assert "far larger than any" in _refused(p)
    monkeypatch.setattr(reader, "MAX_JSON_BYTES", 10)
    small = tmp_path / "s.json"
    small.write_text('{"a": [1, 2, 3, 4]}')
    assert "far larger" in _refused(small)


@pytest.mark.parametrize(
    "where,typo,guess",
    [
        ("placements[2]", "survyed", "surveyed"),
        ("cameras[0]", "focal_lenght_mm", "focal_length_mm"),
        ("cameras[0]", "positon_hint_m", "position_hint_m"),
        ("cameras[0].grid", "row_steps_m", "row_step_m"),
        ("target", "dot_size", "dot_size_m"),
    ],
)
def test_survey_unknown_field_names_the_closest(tmp_path, where, typo, guess):
    d = _doc_survey()
    node = d
    for part in re.findall(r"[^.\[\]]+|\[\d+\]", where):
        node = node[int(part[1:-1])] if part.startswith("[") else node[part]
    node[typo] = node.pop(guess, True)
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(d))
    msg = _refused(p, survey_io.load_survey)
    assert f"field '{where}.{typo}'" in msg and f"did you mean '{guess}'?" in msg


def test_site_unknown_field_names_the_closest(tmp_path):
    d = _site()
    d["cameras"][3]["focal_lenght_mm"] = d["cameras"][3].pop("focal_length_mm")
    p = tmp_path / "site.json"
    p.write_text(json.dumps(d))
    msg = _refused(p, load_site)
    assert "field 'cameras[3].focal_lenght_mm'" in msg and "did you mean 'focal_length_mm'?" in msg


def test_unknown_top_level_fields_are_kept_and_near_misses_warned(tmp_path):
    d = _doc_survey()
    d["site_notes"] = {"by": "crew 2"}
    d["placement"] = []  # a near miss of "placements"
    p = tmp_path / "survey.json"
    p.write_text(json.dumps(d))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        s = survey_io.load_survey(p)
    assert s.extra["site_notes"] == {"by": "crew 2"}
    assert [str(x.message) for x in w if issubclass(x.category, InputWarning)] == [
        f"{p}: top-level field 'placement' is not a field of a survey (kept as it is); did you mean 'placements'?"
    ]
    survey_io.save_survey(tmp_path / "again.json", s)
    assert json.loads((tmp_path / "again.json").read_text())["site_notes"] == {"by": "crew 2"}
    sd = _site()
    sd["survey_crew"] = "A"
    q = tmp_path / "site.json"
    q.write_text(json.dumps(sd))
    assert site_to_dict(load_site(q))["survey_crew"] == "A"


def test_every_known_field_is_documented():
    text = DOCS.read_text()
    for kind, names in KNOWN_FIELDS.items():
        if kind.startswith("result"):
            continue  # written by Domino Grid; documented as prose
        for name in names:
            assert f"`{name}`" in text or f"{name}`" in text or f".{name}" in text, (kind, name)
    assert {"survey.camera", "survey.placement", "site.camera"} <= CLOSED


def test_reading_a_field_missing_from_the_table_is_a_programming_error():
    from domino_grid.core.io.reader import Fields

    f = Fields({"name": "a"}, "<x>", kind="survey.camera")
    with pytest.raises(KeyError, match="KNOWN_FIELDS"):
        f.string("lens_modle")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), "6", True, None])
def test_non_finite_and_wrong_types_name_the_field(tmp_path, bad):
    d = _doc_survey()
    d["cameras"][0]["focal_length_mm"] = bad
    p = tmp_path / "s.json"
    p.write_text(json.dumps(d))
    if bad is None:
        assert survey_io.load_survey(p).photos[0].focal_length_mm is None  # null: not given
        return
    assert "field 'cameras[0].focal_length_mm'" in _refused(p, survey_io.load_survey)
