"""Countdown and auto-start/auto-stop rules, on a fake clock and the frames' own times."""

from __future__ import annotations

import pytest

from kinect.session import AutoRecord, AutoState, Countdown


class FakeClock:
    def __init__(self):
        self.t = 50.0

    def __call__(self):
        return self.t


def test_countdown_announces_each_second_once_even_when_polled_late():
    clock = FakeClock()
    c = Countdown(clock)
    assert not c.running and c.poll() == [] and c.due_s() is None
    c.start(3)
    assert c.poll() == [3] and c.running and c.seconds_left == 3
    assert c.poll() == []
    assert c.due_s() == pytest.approx(1.0)
    clock.t += 0.999
    assert c.poll() == []
    clock.t += 0.001
    assert c.poll() == [2]
    clock.t += 1.7  # a late poll: nothing lost, nothing doubled
    assert c.poll() == [1]
    assert c.due_s() == pytest.approx(0.3)
    clock.t += 5.0
    assert c.poll() == [0] and not c.running and c.seconds_left is None
    assert c.poll() == []


def test_countdown_of_zero_starts_at_once_and_cancel_stops_it():
    clock = FakeClock()
    c = Countdown(clock)
    c.start(0)
    assert c.poll() == [0] and not c.running
    c.start(5)
    clock.t += 10
    assert c.poll() == [5, 4, 3, 2, 1, 0]
    c.start(2)
    c.poll()
    c.cancel()
    clock.t += 3
    assert c.poll() == [] and not c.running
    with pytest.raises(ValueError):
        c.start(-1)


def frames(auto, seq, *, recording=False):
    """observe() over (time, anyone) pairs; the non-None decisions with their times."""
    return [(t, d) for t, anyone in seq
            if (d := auto.observe(t, anyone, recording=recording)) is not None]


def test_auto_start_arms_on_an_empty_floor_then_starts_on_the_first_dancer():
    auto = AutoRecord()
    assert auto.state is AutoState.OFF
    assert frames(auto, [(0.0, False), (0.1, True)]) == []  # not enabled
    auto.start_enabled = True
    assert auto.state is AutoState.WAITING_CLEAR
    # Dancers in view when it is ticked: no take until the floor has been clear.
    assert frames(auto, [(0.2, True), (0.3, True)]) == []
    assert auto.state is AutoState.WAITING_CLEAR
    assert frames(auto, [(0.4, False)]) == [] and auto.state is AutoState.ARMED
    assert frames(auto, [(0.5, False), (0.6, True)]) == [(0.6, "start")]
    assert auto.state is AutoState.WAITING_CLEAR


def test_auto_start_is_disarmed_while_recording():
    auto = AutoRecord()
    auto.start_enabled = True
    frames(auto, [(0.0, False)])
    assert auto.state is AutoState.ARMED
    auto.recording_started()
    assert frames(auto, [(0.1, True), (0.2, False)], recording=True) == []
    # Back to idle with a dancer in view: waits for the floor to clear first.
    assert frames(auto, [(0.3, True)]) == []


def test_auto_stop_after_seconds_of_nobody_on_the_frames_clock():
    auto = AutoRecord()
    auto.stop_after_s = 1.0
    seq = [(k / 30, k < 30) for k in range(100)]
    decisions = frames(auto, seq, recording=True)
    assert decisions[0] == (pytest.approx(60 / 30), "stop")


def test_auto_stop_restarts_its_reckoning_when_time_goes_back():
    auto = AutoRecord()
    auto.stop_after_s = 1.0
    assert frames(auto, [(5.0, False), (5.9, False)], recording=True) == []
    # A seek back: nobody-time counts again from the new frame.
    assert frames(auto, [(1.0, False), (1.9, False)], recording=True) == []
    assert frames(auto, [(2.0, False)], recording=True) == [(2.0, "stop")]


def test_auto_stop_off_never_stops():
    auto = AutoRecord()
    assert frames(auto, [(k, False) for k in range(100)], recording=True) == []
