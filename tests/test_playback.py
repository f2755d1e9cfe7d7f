"""The playback clock and the review's playback model, on a fake clock."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kinect.playback import Playback, PlaybackClock


class FakeClock:
    def __init__(self, t: float = 100.0):
        self.t = t

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


def test_clock_runs_with_speed_and_freezes_when_paused():
    clock = FakeClock()
    c = PlaybackClock(clock, position_s=2.0)
    assert c.paused and c.position_s == 2.0 and c.due(3.0) == math.inf
    c.resume()
    clock.advance(1.0)
    assert c.position_s == pytest.approx(3.0)
    c.set_speed(2.0)
    clock.advance(1.0)
    assert c.position_s == pytest.approx(5.0)
    assert c.due(7.0) == pytest.approx(clock.t + 1.0)
    c.pause()
    clock.advance(10.0)
    assert c.position_s == pytest.approx(5.0)
    c.resume()
    clock.advance(0.5)
    assert c.position_s == pytest.approx(6.0)
    c.seek(1.0)
    assert c.position_s == pytest.approx(1.0)
    with pytest.raises(ValueError):
        c.set_speed(0)
    with pytest.raises(ValueError):
        c.set_speed(float("nan"))


def test_no_drift_over_a_million_ticks():
    clock = FakeClock(0.0)
    c = PlaybackClock(clock)
    c.resume()
    for _ in range(1_000_000 // 1000):
        for _ in range(1000):
            clock.advance(1 / 60)
        c.position_s  # reading it changes nothing
    assert c.position_s == pytest.approx(1_000_000 / 60, abs=1e-6)


def make(times, clock, frame_time_s=1 / 30):
    return Playback(np.asarray(times, dtype=float), frame_time_s=frame_time_s, clock=clock)


def test_playback_honours_the_recorded_timing_and_gaps():
    clock = FakeClock()
    # 0, 1/30, 2/30, then a 2 s gap
    times = [10.0, 10 + 1 / 30, 10 + 2 / 30, 12 + 2 / 30]
    p = make(times, clock)
    assert p.duration_s == pytest.approx(2 + 3 / 30)
    p.play()
    assert p.update() == 0
    clock.advance(1.5 / 30)
    assert p.update() == 1
    clock.advance(1.0)
    assert p.update() == 2  # inside the gap the last frame before it stays
    clock.advance(1.05)
    assert p.update() == 3 and p.playing
    clock.advance(1 / 30)
    assert p.update() == 3 and not p.playing  # stopped at the end


def test_loop_wraps_keeping_the_overshoot():
    clock = FakeClock()
    p = make(np.arange(30) / 30, clock)  # one second
    p.loop = True
    p.play()
    clock.advance(1.0 + 5.2 / 30)
    assert p.update() == 5 and p.playing
    clock.advance(1.0)
    assert p.update() == 5


def test_play_from_the_end_starts_over_step_and_seek_pause():
    clock = FakeClock()
    p = make(np.arange(10) / 30, clock)
    p.seek(99)
    assert p.frame == 9
    p.play()
    assert p.frame == 0 and p.playing
    p.step(3)
    assert p.frame == 3 and not p.playing
    p.step(-10)
    assert p.frame == 0
    p.set_speed(2.0)
    p.play()
    clock.advance(2 / 30 + 1e-9)
    assert p.update() == 4
    p.seek_time(1 / 30)
    assert p.frame == 1 and p.playing
    clock.advance(0.6 / 30)
    assert p.update() == 2


def test_a_single_frame_or_empty_recording_never_plays():
    clock = FakeClock()
    one = make([0.0], clock)
    one.play()
    assert not one.playing and one.update() == 0
    empty = Playback(np.zeros(0), frame_time_s=1 / 30, clock=clock)
    empty.play()
    empty.seek(3)
    assert not empty.playing and empty.update() == 0 and empty.duration_s == 0.0
