"""The BVH file names of a recording: NAME.bvh, NAME_dancerK.bvh, and free names for "keep both"."""

from __future__ import annotations

from convert.names import bvh_paths, dancer_number, existing_bvh_files, free_stem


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
