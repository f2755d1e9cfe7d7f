"""Settings persist in QSettings, validate, and fall back to defaults on bad stored values."""

from __future__ import annotations

from pathlib import Path

import platformdirs
import pytest

pytest.importorskip("PySide6")
pytest.importorskip("pytestqt")

from PySide6.QtCore import QSettings  # noqa: E402

from app.settings import Settings, SettingsDialog  # noqa: E402
from kinect.webcam import Webcam  # noqa: E402
from convert.pipeline import CLEAN_DEFAULT  # noqa: E402

DEFAULTS = dict(profile="motionbuilder", units="cm", method="exact", rotation_order="ZXY",
                fps_out=30.0, countdown_s=3, beep=True, auto_start=False, auto_stop_s=0.0,
                last_source="demo", pending_conversions=[], follow_dancers=False,
                clean=CLEAN_DEFAULT, live_filter=True, image_view=True, image_kind="depth",
                reference_camera="")
CHANGED = dict(profile="kinect", units="m", method="paper", rotation_order="XYZ", fps_out=60.0,
               countdown_s=5, beep=False, auto_start=True, auto_stop_s=2.5,
               last_source="/data/take.ktake", pending_conversions=["/data/a, b.ktake"],
               follow_dancers=True, clean=not CLEAN_DEFAULT, live_filter=False, image_view=False,
               image_kind="color", reference_camera="/dev/video2")


def ini_settings(path: Path) -> Settings:
    return Settings(QSettings(str(path), QSettings.Format.IniFormat))


def test_defaults(qapp, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    assert {name: getattr(s, name) for name in DEFAULTS} == DEFAULTS
    assert s.output_dir == platformdirs.user_data_path("dancecap") / "takes"
    assert set(Settings.NAMES) == set(DEFAULTS) | {"output_dir"}
    assert s.conversion_options() == dict(method="exact", profile="motionbuilder", units="cm",
                                          rotation_order="ZXY", fps=30.0, clean=CLEAN_DEFAULT)


def test_changes_persist_across_a_new_settings_on_the_same_file(qapp, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    for name, value in CHANGED.items():
        setattr(s, name, value)
    s.output_dir = tmp_path / "takes"
    again = ini_settings(tmp_path / "s.ini")
    assert {name: getattr(again, name) for name in CHANGED} == CHANGED
    assert again.output_dir == tmp_path / "takes"
    assert type(again.countdown_s) is int and type(again.beep) is bool


def test_a_change_is_written_to_disk_at_once(qapp, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    s.units = "m"
    assert "units=m" in (tmp_path / "s.ini").read_text()


def test_bad_stored_values_read_as_defaults(qapp, tmp_path):
    (tmp_path / "s.ini").write_text(
        "[General]\nprofile=blender\nunits=inch\nmethod=\nrotation_order=XXY\nfps_out=-3\n"
        "countdown_s=2.5\nbeep=maybe\nauto_start=7\nauto_stop_s=nan\noutput_dir=\n")
    s = ini_settings(tmp_path / "s.ini")
    assert {name: getattr(s, name) for name in DEFAULTS} == DEFAULTS
    assert s.output_dir == platformdirs.user_data_path("dancecap") / "takes"


def test_rotation_order_is_stored_upper_case(qapp, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    s.rotation_order = "yxz"
    assert ini_settings(tmp_path / "s.ini").rotation_order == "YXZ"


@pytest.mark.parametrize("name, value", [("profile", "blender"), ("units", "mm"),
                                         ("method", "fast"), ("rotation_order", "XY"),
                                         ("fps_out", 0), ("countdown_s", -1), ("countdown_s", 1.5),
                                         ("auto_stop_s", -1.0), ("output_dir", ""),
                                         ("beep", "loud"), ("last_source", ""),
                                         ("image_kind", "infrared"), ("reference_camera", 3)])
def test_setting_a_bad_value_raises_and_keeps_the_old_one(qapp, tmp_path, name, value):
    s = ini_settings(tmp_path / "s.ini")
    before = getattr(s, name)
    with pytest.raises(ValueError):
        setattr(s, name, value)
    assert getattr(s, name) == before


def test_changed_is_emitted_once_per_real_change(qtbot, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    names = []
    s.changed.connect(names.append)
    s.countdown_s = 5
    s.countdown_s = 5
    s.auto_start = True
    assert names == ["countdown_s", "auto_start"]


def test_the_dialog_edits_every_setting_on_ok_only(qtbot, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    dialog = SettingsDialog(s, webcams=[Webcam("/dev/video0", "Studio cam", "v4l2"),
                                        Webcam("/dev/video2", "Side cam", "v4l2")])
    qtbot.addWidget(dialog)
    assert dialog.countdown_s.value() == 3 and dialog.output_dir.text() == str(s.output_dir)
    assert [dialog.reference_camera.itemText(i) for i in range(3)] == [
        "None", "Studio cam (/dev/video0)", "Side cam (/dev/video2)"]
    assert dialog.reference_camera.currentData() == ""
    dialog.reference_camera.setCurrentIndex(2)
    dialog.conversion.profile.setCurrentText("kinect")
    dialog.conversion.units.setCurrentText("m")
    dialog.conversion.method.setCurrentText("paper")
    dialog.conversion.rotation_order.setCurrentText("XYZ")
    dialog.conversion.fps.setValue(60)
    dialog.conversion.clean.setChecked(not CHANGED["clean"])
    dialog.conversion.clean.setChecked(CHANGED["clean"])
    dialog.live_filter.setChecked(CHANGED["live_filter"])
    dialog.countdown_s.setValue(5)
    dialog.beep.setChecked(False)
    dialog.auto_start.setChecked(True)
    dialog.auto_stop_s.setValue(2.5)
    dialog.output_dir.setText(str(tmp_path / "out"))
    dialog.reject()
    assert s.profile == "motionbuilder"
    dialog.accept()
    again = ini_settings(tmp_path / "s.ini")
    in_dialog = set(CHANGED) - {"last_source", "pending_conversions", "follow_dancers",
                                "image_view", "image_kind"}
    assert {name: getattr(again, name) for name in in_dialog} == {
        name: CHANGED[name] for name in in_dialog}
    assert again.output_dir == tmp_path / "out"


def test_a_list_of_one_path_survives_the_ini_file(qapp, tmp_path):
    # An ini file stores a one-item list as a plain string; the setting keeps it a list.
    s = ini_settings(tmp_path / "s.ini")
    s.pending_conversions = ["/takes/a.ktake"]
    assert ini_settings(tmp_path / "s.ini").pending_conversions == ["/takes/a.ktake"]
    (tmp_path / "s.ini").write_text("[General]\npending_conversions=/takes/a.ktake\n")
    assert ini_settings(tmp_path / "s.ini").pending_conversions == []


def test_the_dialog_shows_the_session_folder_and_leaves_it_to_the_caller(qtbot, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    s.output_dir = tmp_path / "from-settings"
    dialog = SettingsDialog(s, takes_dir=tmp_path / "from-output")
    qtbot.addWidget(dialog)
    assert dialog.output_dir.text() == str(tmp_path / "from-output")
    dialog.output_dir.setText(str(tmp_path / "chosen"))
    dialog.accept()
    assert dialog.takes_dir() == tmp_path / "chosen"
    assert s.output_dir == tmp_path / "from-settings"


def test_a_reference_camera_no_longer_connected_is_still_shown(qtbot, tmp_path):
    s = ini_settings(tmp_path / "s.ini")
    s.reference_camera = "/dev/video7"
    dialog = SettingsDialog(s, webcams=[])
    qtbot.addWidget(dialog)
    assert dialog.reference_camera.currentText() == "/dev/video7 (not connected)"
    dialog.accept()
    assert s.reference_camera == "/dev/video7"
