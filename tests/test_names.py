"""The BVH file names of a recording: NAME.bvh, NAME_dancerK.bvh, free names for "keep both",
and safe file names from any title."""

from __future__ import annotations

import unicodedata
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from convert.names import bvh_paths, dancer_number, existing_bvh_files, free_stem, safe_name


def test_one_dancer_or_several(tmp_path):
    assert bvh_paths(tmp_path, "salsa", 1) == [tmp_path / "salsa.bvh"]
    assert bvh_paths(tmp_path, "salsa", 2) == [tmp_path / "salsa_dancer1.bvh",
                                               tmp_path / "salsa_dancer2.bvh"]


def test_dancer_number():
    assert dancer_number("x/salsa_dancer2.bvh") == 2
    assert dancer_number("salsa_dancer12.bvh") == 12
    assert dancer_number("salsa.bvh") is None
    assert dancer_number("salsa_dancer0.bvh") is None
    assert dancer_number("salsa_dancerX.bvh") is None


def test_existing_files_in_dancer_order_and_only_this_stem(tmp_path):
    for name in ("a_dancer10.bvh", "a_dancer2.bvh", "a_dancer1.bvh", "a-2_dancer1.bvh",
                 "a_dancerx.bvh", "b_dancer1.bvh"):
        (tmp_path / name).write_text("")
    assert [p.name for p in existing_bvh_files(tmp_path, "a")] == [
        "a_dancer1.bvh", "a_dancer2.bvh", "a_dancer10.bvh"]
    (tmp_path / "a.bvh").write_text("")
    assert existing_bvh_files(tmp_path, "a") == [tmp_path / "a.bvh"]


def test_glob_characters_in_a_stem_are_literal(tmp_path):
    (tmp_path / "[x]_dancer1.bvh").write_text("")
    (tmp_path / "x_dancer1.bvh").write_text("")
    assert [p.name for p in existing_bvh_files(tmp_path, "[x]")] == ["[x]_dancer1.bvh"]


def test_free_stem_skips_names_taken_by_any_dancer_count(tmp_path):
    assert free_stem(tmp_path, "a", 2) == "a"
    (tmp_path / "a_dancer2.bvh").write_text("")
    assert free_stem(tmp_path, "a", 2) == "a-2"
    (tmp_path / "a-2.bvh").write_text("")  # a one-dancer export under the next name
    assert free_stem(tmp_path, "a", 2) == "a-3"
    assert free_stem(tmp_path, "a", 1) == "a-3"


# -- safe_name: any title as a file name every OS accepts -------------------------------------

_FORBIDDEN = set('/\\<>:"|?*')


@pytest.mark.parametrize("title, expected", [
    ("Jota de Calanda take 3", "Jota de Calanda take 3"),
    ("../../x", "_.._x"),
    ("a/b\\c", "a_b_c"),
    ('what? <a|b> "c": *', "what_ _a_b_ _c__ _"),
    ("line\nbreak\ttab\x00nul\x1besc", "line_break_tab_nul_esc"),
    ("  .hidden.  ", "hidden"),
    (".", "take"), ("..", "take"), ("", "take"), ("   ", "take"),
    ("CON", "CON_"), ("con", "con_"), ("nul.txt", "nul_.txt"), ("Com1.tar.gz", "Com1_.tar.gz"),
    ("LPT9", "LPT9_"), ("COM\u00b9", "COM\u00b9_"), ("CON .bvh", "CON_.bvh"),
    ("CONSOLE", "CONSOLE"), ("COM10", "COM10"), ("aux-2", "aux-2"),
    ("evil\u202etxt.exe", "evil_txt.exe"),
])
def test_safe_name_cases(title, expected):
    assert safe_name(title) == expected


def test_safe_name_is_nfc_and_cut_on_a_character_boundary():
    decomposed = "Jose\u0301"  # e + combining acute
    assert safe_name(decomposed) == "Jos\u00e9"
    name = safe_name("\u00e9" * 80, max_bytes=101)  # 2 bytes each: 50 fit, not half of the 51st
    assert name == "\u00e9" * 50
    assert len(safe_name("\U0001f483" * 40)) == 25  # 4-byte characters, 100 bytes


def test_safe_name_fallback_is_made_safe_too():
    assert safe_name("", fallback="walk") == "walk"
    assert safe_name("...", fallback="../x") == "_x"
    assert safe_name("", fallback="..") == "take"


def test_a_title_that_climbs_stays_in_the_folder(tmp_path):
    path = tmp_path / safe_name("../../x")
    path.write_text("")
    assert path.resolve().parent == tmp_path.resolve()


@settings(max_examples=400, deadline=None)
@given(text=st.text(max_size=300), max_bytes=st.integers(8, 255))
def test_safe_name_any_text(tmp_path_factory, text, max_bytes):
    folder = tmp_path_factory.getbasetemp()
    name = safe_name(text, max_bytes=max_bytes)
    assert name
    assert not _FORBIDDEN & set(name)
    assert not any(unicodedata.category(c) in ("Cc", "Cs") for c in name)
    assert name not in (".", "..") and name == name.strip(". ")
    assert len(name.encode("utf-8")) <= max_bytes
    assert unicodedata.is_normalized("NFC", name)
    reserved = ("CON", "PRN", "AUX", "NUL", "COM1", "LPT1")
    assert name.split(".")[0].rstrip(" ").upper() not in reserved
    assert Path(folder, name).resolve().parent == folder.resolve()
