"""Shared fixtures: where the real recordings are."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = Path(os.environ.get("DANCECAP_SHARED_DATA", REPO.parent / "shared" / "data"))


def pytest_configure(config):
    # Qt must share GL contexts before the QApplication exists, or a second
    # GLViewWidget in the process draws nothing (pyqtgraph caches shaders
    # per class).  Done here so it precedes pytest-qt's qapp fixture.
    # Without an X server, widgets still work on the offscreen platform (no GL there).
    if not os.environ.get("DISPLAY"):
        os.environ["QT_QPA_PLATFORM"] = "offscreen"
    try:
        from PySide6 import QtCore, QtWidgets
    except ImportError:
        return
    QtWidgets.QApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)


def has_gl_display() -> bool:
    """A real X server with Qt's xcb platform: what the GL tests need."""
    return bool(os.environ.get("DISPLAY")) and os.environ.get("QT_QPA_PLATFORM", "xcb") == "xcb"


@pytest.fixture
def gl_required():
    """Skips a test that draws with OpenGL when there is no X server (CI has Xvfb)."""
    if not has_gl_display():
        pytest.skip("needs OpenGL on an X server: run through tools/test.sh (Xvfb) "
                    "or set DISPLAY and QT_QPA_PLATFORM=xcb")


@pytest.fixture
def settings(tmp_path):
    """App settings in a throwaway ini file (never the user's), no countdown, no beep."""
    from PySide6.QtCore import QSettings

    from app.settings import Settings

    s = Settings(QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat))
    s.countdown_s = 0
    s.beep = False
    return s


@pytest.fixture(scope="session")
def data_dir() -> Path:
    """The real recordings in ../shared/data (see their READMEs)."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real recordings not found at {SHARED_DATA} (set DANCECAP_SHARED_DATA)")
    return SHARED_DATA


@pytest.fixture(autouse=True)
def no_thread_leak():
    """Every test must stop the threads it starts (sources, recorders, workers)."""
    before = set(threading.enumerate())
    yield
    # A _DummyThread is how Python sees a thread it did not start (a QThread
    # that called threading.current_thread()); no_qthread_leak checks those.
    leaked = [t for t in threading.enumerate() if t not in before and t.is_alive()
              and not isinstance(t, threading._DummyThread)]
    assert not leaked, f"threads left running: {leaked}"


@pytest.fixture(autouse=True)
def no_qthread_leak(monkeypatch):
    """Every test must stop the Qt threads it starts (after napari's dangling-thread checks).

    Every ``QThread.start()`` during the test is recorded, and Qt's global
    thread pool (where the app's workers run) must be idle at the end.  A
    thread whose work is done may take a moment to end after its last signal,
    so each gets a few seconds before it counts as leaked.
    """
    try:
        from PySide6 import QtCore
    except ImportError:  # no PySide6: there are no Qt threads to leak
        yield
        return
    started = []
    original_start = QtCore.QThread.start

    def recording_start(self, *args, **kwargs):
        started.append(self)
        return original_start(self, *args, **kwargs)

    monkeypatch.setattr(QtCore.QThread, "start", recording_start)
    yield
    leaked = [t for t in started if _running(t) and not t.wait(3000)]
    assert not leaked, f"QThreads left running: {leaked}"
    pool = QtCore.QThreadPool.globalInstance()
    assert pool.waitForDone(5000), f"{pool.activeThreadCount()} thread-pool workers left running"


def _running(thread) -> bool:
    try:
        return thread.isRunning()
    except RuntimeError:  # its C++ object is gone, so it is not running
        return False
