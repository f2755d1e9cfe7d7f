"""Child process of the video SIGKILL test: records bar-code frames until killed.

``python video_writer_child.py TAKE KIND`` records KIND images (through a
:class:`kinect.video.VideoRecorder`, fed as a replay feeds it, so none is
dropped) beside TAKE, and prints each frame's index once the recorder's
thread has handed it to the encoder.  Frame ``i`` is :func:`frame_time_s`
seconds and spells ``i`` (tests/video_fixtures.py).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from kinect.video import VideoRecorder  # noqa: E402
from tests.video_fixtures import ImageFeed, code_image, image  # noqa: E402

# A safety stop, so that a child whose parent died does not fill the disk.
MAX_FRAMES = 100_000
GAP_AFTER = 45
GAP_S = 2.5


def frame_time_s(i: int) -> float:
    """A device clock in microseconds, with a gap of 2.5 s after frame 45."""
    return round(4321.0 + i / 30 + (GAP_S if i > GAP_AFTER else 0.0) + (i % 7) * 0.000_413, 6)


def main(take: str, kind: str) -> None:
    feed = ImageFeed(live=False)
    recorder = VideoRecorder(feed, take, kind)
    recorder.start()
    for i in range(MAX_FRAMES):
        feed.deliver(image(kind, i, frame_time_s(i), code_image(kind, i)))
        while recorder.frames_written <= i:
            if recorder.finished.is_set():
                raise SystemExit(f"the recorder ended: {recorder.error}")
            time.sleep(0.0005)
        print(i, flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
