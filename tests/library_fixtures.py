"""Fixtures of the Library pane's tests: a takes folder, the trash kept inside the test,
a capture controller on the folder."""

from __future__ import annotations

import pytest


@pytest.fixture
def trash_home(tmp_path, monkeypatch):
    """The desktop trash inside the test's folder, never the user's."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    monkeypatch.setenv("HOME", str(tmp_path))
    return tmp_path / "xdg" / "Trash"


@pytest.fixture
def folder(tmp_path):
    """An empty takes folder."""
    f = tmp_path / "takes"
    f.mkdir()
    return f


@pytest.fixture
def controller(qtbot, settings, folder):
    """The app's controller with ``folder`` as its takes folder."""
    from app.capture import CaptureController

    c = CaptureController(settings, output_dir=folder)
    yield c
    c.shutdown()
