"""Where dancecap keeps things by default, without Qt (the CLI imports this)."""

from __future__ import annotations

import configparser
import os
from pathlib import Path

import platformdirs


def default_output_dir() -> Path:
    """Where takes go unless ``--output`` or the settings say otherwise."""
    return platformdirs.user_data_path("dancecap") / "takes"


def settings_file() -> Path:
    """The app's settings file on Linux and macOS (QSettings' native INI there)."""
    return platformdirs.user_config_path("dancecap") / "dancecap.conf"


def takes_folder() -> Path:
    """The takes folder the app records into: the one chosen in its settings, else the default.

    Read without Qt from the settings file; where that is not an INI file
    (Windows keeps QSettings in the registry) or it names no folder, the
    default.
    """
    parser = configparser.ConfigParser(interpolation=None)
    try:
        parser.read(settings_file(), encoding="utf-8")
        value = parser.get("General", "output_dir", fallback="").strip().strip('"')
    except (configparser.Error, OSError, UnicodeDecodeError):
        value = ""
    return Path(value) if value and os.path.isabs(value) else default_output_dir()


def keeps_journal(take: str | os.PathLike) -> bool:
    """Whether files made from ``take`` are checksummed into its journal: every take
    but the bundled demo, which is part of the installed program (often read-only,
    and shared by every user)."""
    from resources import DEMO_TAKE

    try:
        return not Path(take).resolve().samefile(DEMO_TAKE)
    except OSError:
        return True
