"""convert_steps under superqt's thread_worker, as the app runs a conversion: quitting the
worker between dancers keeps the first file whole and writes no second one."""

from __future__ import annotations

import pytest

pytest.importorskip("superqt", reason="the app's workers need superqt")
pytest.importorskip("pytestqt", reason="needs pytest-qt")

from PySide6.QtCore import Qt  # noqa: E402
from superqt.utils import thread_worker  # noqa: E402

from convert.bvh import read_bvh  # noqa: E402
from convert.pipeline import convert_steps  # noqa: E402
from kinect.take import open_take  # noqa: E402
from resources import DEMO_TAKE  # noqa: E402


def test_quitting_the_worker_between_dancers_keeps_the_first_file_only(qtbot, tmp_path):
    duet = open_take(DEMO_TAKE).motion
    worker = thread_worker(convert_steps, start_thread=False)(duet, tmp_path, name="duet")
    seen = []

    def on_step(step):
        seen.append(step[1])
        if step[1] == "solving dancer 2 of 2":
            worker.quit()

    # Direct: the step is seen in the worker's thread as it is yielded, so quit()
    # lands before the worker asks for the next step (a queued slot would race it).
    worker.yielded.connect(on_step, Qt.ConnectionType.DirectConnection)
    with qtbot.waitSignal(worker.finished, timeout=60_000):
        worker.start()
    assert seen == ["cleaning up the motion", "solving dancer 1 of 2", "writing duet_dancer1.bvh",
                    "solving dancer 2 of 2"]
    assert (tmp_path / "duet_dancer1.bvh").is_file()
    assert read_bvh(tmp_path / "duet_dancer1.bvh").n_frames == duet.n_frames
    assert not (tmp_path / "duet_dancer2.bvh").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["duet_dancer1.bvh"]


def test_the_worker_returns_the_converted_dancers(qtbot, tmp_path):
    duet = open_take(DEMO_TAKE).motion
    worker = thread_worker(convert_steps, start_thread=False)(duet, tmp_path, name="duet", units="m")
    with qtbot.waitSignal(worker.returned, timeout=60_000) as returned:
        worker.start()
    paths = [r.path for r in returned.args[0]]
    assert paths == [tmp_path / "duet_dancer1.bvh", tmp_path / "duet_dancer2.bvh"]
