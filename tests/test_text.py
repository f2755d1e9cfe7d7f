"""The app's one time formatter and its dancer labels."""

from __future__ import annotations

import pytest

pytest.importorskip("PySide6")

from app.text import body_label, format_clock  # noqa: E402


@pytest.mark.parametrize("seconds, text", [(0, "00:00.0"), (59.94, "00:59.9"), (59.96, "01:00.0"),
                                           (83.25, "01:23.2"), (4500, "75:00.0"),
                                           (-1, "00:00.0"), (float("nan"), "00:00.0")])
def test_format_clock(seconds, text):
    assert format_clock(seconds) == text


def test_body_label():
    assert body_label(0) == "Dancer 1" and body_label(1, short=True) == "2"
    assert body_label(0, ["Ana", " "]) == "Ana"
    assert body_label(1, ["Ana", " "]) == "Dancer 2"
    assert body_label(2, ["Ana"], short=True) == "3"
