"""Starting the desktop app: ``dancecap [--source demo|device|FILE] [--output DIR]``."""

from __future__ import annotations

import sys
from pathlib import Path


def start_session(source: str | None = None, output: Path | None = None, settings=None):
    """The main window of a session, shown and playing; for :func:`run_app` and tests.

    ``output`` is the session's takes folder (created with its parents if
    missing, which the status bar says); ``source`` what plays (default: the
    last one used, else the demo).  Takes a previous session left
    unconverted are converted in the background.
    """
    from app.capture import CaptureController
    from app.settings import Settings
    from app.window import MainWindow

    settings = settings if settings is not None else Settings()
    controller = CaptureController(settings, output_dir=output)
    window = MainWindow(controller, settings)
    window.show()
    controller.ensure_takes_dir()
    controller.open_source(source or settings.last_source or "demo")
    if controller.source is None:
        # The last source could not be read (moved, deleted): the demo always can.
        controller.open_source("demo")
    controller.resume_pending_conversions()
    return window


def run_app(source: str | None = None, output: Path | None = None, argv: list[str] | None = None) -> int:
    """Opens the main window (see :func:`start_session`) and runs until it closes."""
    from PySide6 import QtCore, QtWidgets

    # Before the QApplication exists: GL views share contexts, or a second one draws nothing.
    QtWidgets.QApplication.setAttribute(QtCore.Qt.ApplicationAttribute.AA_ShareOpenGLContexts)
    app = QtWidgets.QApplication.instance() or QtWidgets.QApplication(argv or sys.argv[:1])
    app.setApplicationName("dancecap")
    app.setOrganizationName("dancecap")
    window = start_session(source, output)  # noqa: F841 - kept alive while the app runs
    return app.exec()
