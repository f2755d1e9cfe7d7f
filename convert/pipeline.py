"""From a recording to BVH files: the steps, in order, for every dancer.

0. With ``clean`` (the default of the CLI and the app), :func:`convert.cleanup.clean_body`
   repairs what the sensor got wrong (left/right swaps, glitches, jitter, the
   floor's tilt, skating feet); without it the conversion is exact to the
   recording.
1. :func:`convert.timing.resample_body` puts one dancer on a uniform time grid
   and fills what the sensor missed (short gaps interpolated, long gaps held).
2. :func:`convert.profiles.build_rig` builds the BVH skeleton: names, rest
   pose and median bone lengths for the chosen profile and units.
3. The positions go to BVH space (:func:`convert.rig.camera_to_bvh`) and a
   solver (``exact``: :func:`convert.solve.solve_exact`, or the paper's
   method: :func:`convert.paper.solve_paper`) turns them into joint rotations.
4. :func:`convert.bvh.write_bvh` writes Euler angles in the rig's channel order.

The choices (:data:`METHODS`, :data:`PROFILES`, :data:`UNITS`,
:data:`ROTATION_ORDERS`) are defined once and imported by the CLI and the app.
:func:`convert_steps` is the conversion as a generator of progress steps (for
a cancellable worker); :func:`convert_to_bvh_files` runs it with ``progress``
and ``cancel`` callbacks.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable, Generator, Iterable

import numpy as np

from convert.bvh import write_bvh
from convert.cleanup import CleanupReport, clean_bodies, clean_body
from convert.errors import ConvertError, OutputExists
from convert.fileio import SetInProgress
from convert.motion import Motion
from convert.names import BVH_SUFFIX, bvh_paths
from convert.paper import solve_paper
from convert.profiles import PROFILES, build_rig
from convert.rig import UNITS_PER_M, Rig, camera_to_bvh, check_units
from convert.rotations import ROTATION_ORDERS, check_rotation_order
from convert.solve import solve_exact
from convert.timing import MAX_GAP_S, FillReport, check_clock, dancers, resample_body

# The choices of a conversion, for the CLI and the app to offer.
METHODS = ("exact", "paper")
UNITS = tuple(UNITS_PER_M)
# Whether a conversion cleans the motion first unless told (the CLI's --clean, the settings).
CLEAN_DEFAULT = True

__all__ = ["METHODS", "PROFILES", "UNITS", "ROTATION_ORDERS", "CLEAN_DEFAULT", "Cancelled", "Converted",
           "check_options", "convert_body", "convert_steps", "convert_to_bvh_files", "output_paths"]

Progress = Callable[[float, str], None]


class Cancelled(Exception):
    """The conversion was cancelled; nothing was written for the dancer in progress."""


@dataclass(frozen=True, eq=False)
class Converted:
    """One dancer's BVH motion, before or after writing.

    ``root_position`` (frames, 3) and ``euler_deg`` (frames, joints, 3) are in
    the rig's units and channel order; ``frame_time_s`` is uniform;
    ``report`` says what resampling filled, ``cleanup`` what cleanup repaired
    (None when it was off).
    """

    body: int
    rig: Rig
    root_position: np.ndarray
    euler_deg: np.ndarray
    frame_time_s: float
    report: FillReport
    path: Path | None = None
    cleanup: CleanupReport | None = None

    @property
    def frames(self) -> int:
        return self.euler_deg.shape[0]


def check_options(*, method: str, profile: str, units: str, fps: float, rotation_order: str,
                  clean: bool = True) -> None:
    """Raises ConvertError for an option value that cannot work."""
    if not isinstance(clean, bool):
        raise ConvertError(f"clean must be on or off (True or False), not {clean!r}")
    if method not in METHODS:
        raise ConvertError(f"unknown method {method!r} (choose from {', '.join(METHODS)})")
    if profile not in PROFILES:
        raise ConvertError(f"unknown profile {profile!r} (choose from {', '.join(PROFILES)})")
    check_units(units)
    if not fps > 0:
        raise ConvertError(f"the frame rate must be positive, not {fps}")
    check_rotation_order(rotation_order)


def convert_body(motion: Motion, body: int, *, method: str = "exact", profile: str = "motionbuilder",
                 units: str = "cm", fps: float = 30.0, rotation_order: str = "ZXY",
                 max_gap_s: float = MAX_GAP_S, clean: bool = CLEAN_DEFAULT,
                 timings: dict[str, float] | None = None) -> Converted:
    """Solve one dancer (body slot ``body``) of ``motion``; nothing is written.

    ``clean`` runs :func:`convert.cleanup.clean_body` first (the sensor's
    swaps, glitches, jitter, tilt and foot skate repaired; off: the exact
    conversion of what was recorded).  ``timings``, if given, receives the
    seconds each step took: ``cleanup``, ``resample``, ``rig``, ``solve`` and
    ``euler``.
    """
    check_options(method=method, profile=profile, units=units, fps=fps, rotation_order=rotation_order,
                  clean=clean)
    rotation_order = check_rotation_order(rotation_order)
    # Before cleanup, which sizes its own arrays from the same clock.
    check_clock(motion)
    clock = _Clock(timings)
    cleanup = None
    source, slot = motion, body
    if clean:
        source, cleanup = clean_body(motion, body, max_gap_s=max_gap_s)
        slot = 0
    clock.lap("cleanup")
    sampled = resample_body(source, slot, fps=fps, max_gap_s=max_gap_s)
    del source
    clock.lap("resample")
    rig = build_rig(motion.joint_set, sampled.positions_m, profile=profile, units=units,
                    rotation_order=rotation_order, valid=sampled.valid)
    p_bvh = camera_to_bvh(sampled.positions_m, units)
    orientations, report = sampled.orientations_abs, sampled.report
    # Each whole-take array is dropped as soon as the next step has its own:
    # for an hour-long take the positions are 50 MB, the quaternions 80 MB.
    del sampled
    clock.lap("rig")
    if method == "exact":
        pose = solve_exact(rig, p_bvh, orientations=orientations, frame_time_s=1.0 / fps)
    else:
        pose = solve_paper(rig, p_bvh, orientations=orientations)
    del p_bvh, orientations
    clock.lap("solve")
    root_position = pose.root_position
    euler_deg = pose.euler_deg(rotation_order)
    del pose
    clock.lap("euler")
    return Converted(body=body, rig=rig, root_position=root_position, euler_deg=euler_deg,
                     frame_time_s=1.0 / fps, report=report, cleanup=cleanup)


class _Clock:
    """Lap times into a dict (or nowhere)."""

    def __init__(self, into: dict[str, float] | None) -> None:
        self.into = into
        self.last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        if self.into is not None:
            self.into[name] = now - self.last
        self.last = now


def output_paths(out: str | os.PathLike, name: str, n_dancers: int) -> list[Path]:
    """Where the BVH files go: ``out`` is a file (``x.bvh``) or an existing folder.

    A folder gets ``NAME.bvh`` for one dancer and ``NAME_dancerK.bvh`` for
    several; a file ``x.bvh`` gives the stem ``x`` in its folder, which must
    exist (see :func:`convert.names.bvh_paths`).
    """
    out = Path(out)
    if out.is_dir():
        return bvh_paths(out, name, n_dancers)
    folder = out.parent
    if not folder.is_dir():
        raise ConvertError("folder does not exist", path=folder)
    return bvh_paths(folder, out.stem if out.suffix.lower() == BVH_SUFFIX else out.name, n_dancers)


def convert_steps(motion: Motion, out: str | os.PathLike, *, name: str | None = None,
                  method: str = "exact", profile: str = "motionbuilder", units: str = "cm",
                  fps: float = 30.0, rotation_order: str = "ZXY", max_gap_s: float = MAX_GAP_S,
                  clean: bool = CLEAN_DEFAULT, overwrite: bool = False,
                  inputs: Iterable[str | os.PathLike] = ()
                  ) -> Generator[tuple[float, str], None, list[Converted]]:
    """Convert every dancer of ``motion`` to a BVH file, one step at a time.

    Yields ``(fraction done 0..1, what comes next)`` before each dancer's
    solve and before each file is written, then ``(1.0, "done")``; returns
    (as StopIteration's value) the dancers with their paths.  Closing the
    generator at a yield stops it there: the files already written stay
    whole, nothing of the dancer in progress is written.  This is the form a
    cancellable worker runs (superqt's ``thread_worker`` stops a generator
    between yields); :func:`convert_to_bvh_files` drives it with callbacks.

    ``name`` is the file stem when ``out`` is a folder (default: the source
    file's stem, else ``take``).  Existing files are not replaced unless
    ``overwrite``: every path is checked before anything is written, and
    OutputExists names the first that exists.  ``inputs`` (the command's
    input files) are never written, ``overwrite`` or not: a path that is one
    of them is a ConvertError before anything is written.
    """
    check_options(method=method, profile=profile, units=units, fps=fps, rotation_order=rotation_order,
                  clean=clean)
    check_clock(motion)
    bodies = dancers(motion)
    if not bodies:
        raise ConvertError("no usable skeleton: no dancer was tracked in any frame",
                           path=motion.meta.get("source"))
    if name is None:
        source = motion.meta.get("source")
        name = Path(source).stem if source else "take"
    paths = output_paths(out, name, len(bodies))
    _refuse_inputs(paths, inputs)
    in_progress = SetInProgress(paths)
    if not overwrite:
        for path in paths:
            if path.exists() and not in_progress.is_leftover(path):
                raise OutputExists("already exists", path=path)
    results = []
    steps = 2 * len(bodies) + clean
    cleaned = None
    if clean:
        yield 0.0, "cleaning up the motion"
        # All dancers at once, so that they are levelled to one floor.
        cleaned = clean_bodies(motion, bodies, max_gap_s=max_gap_s)
    # A run killed between dancers leaves its set on record: its files are
    # replaced by this one without --force (convert.fileio.SetInProgress).
    for k, (body, path) in enumerate(zip(bodies, paths)):
        yield (2 * k + clean) / steps, f"solving dancer {k + 1} of {len(bodies)}"
        options = dict(method=method, profile=profile, units=units, fps=fps,
                       rotation_order=rotation_order, max_gap_s=max_gap_s)
        if cleaned is None:
            converted = convert_body(motion, body, clean=False, **options)
        else:
            one, report = cleaned[k]
            cleaned[k] = None  # each dancer's cleaned arrays go once solved
            converted = replace(convert_body(one, 0, clean=False, **options), body=body,
                                cleanup=report)
        yield (2 * k + 1 + clean) / steps, f"writing {path.name}"
        in_progress.writing(path)
        write_bvh(path, converted.rig, converted.root_position, converted.euler_deg,
                  converted.frame_time_s, overwrite=overwrite or in_progress.is_leftover(path))
        results.append(replace(converted, path=path))
    in_progress.done()
    yield 1.0, "done"
    return results


def _refuse_inputs(paths: list[Path], inputs: Iterable[str | os.PathLike]) -> None:
    """ConvertError if an output path is (or links to) one of the inputs."""
    for path in paths:
        if not os.path.exists(path):
            continue
        for source in inputs:
            if os.path.exists(source) and os.path.samefile(path, source):
                raise ConvertError(f"is an input of this conversion ({os.fspath(source)}); "
                                   "never written over, choose another -o", path=path)


def convert_to_bvh_files(motion: Motion, out: str | os.PathLike, *, name: str | None = None,
                         method: str = "exact", profile: str = "motionbuilder", units: str = "cm",
                         fps: float = 30.0, rotation_order: str = "ZXY", max_gap_s: float = MAX_GAP_S,
                         clean: bool = CLEAN_DEFAULT, overwrite: bool = False,
                         inputs: Iterable[str | os.PathLike] = (),
                         progress: Progress | None = None,
                         cancel: threading.Event | None = None) -> list[Converted]:
    """:func:`convert_steps` run to the end; returns the dancers with their paths.

    Each step is passed to ``progress(fraction, what)``; when ``cancel`` is
    set at a step before the last, the conversion stops there with
    :class:`Cancelled` (files already written stay, as in convert_steps).
    """
    steps = convert_steps(motion, out, name=name, method=method, profile=profile, units=units,
                          fps=fps, rotation_order=rotation_order, max_gap_s=max_gap_s,
                          clean=clean, overwrite=overwrite, inputs=inputs)
    try:
        while True:
            fraction, what = next(steps)
            if progress:
                progress(fraction, what)
            if fraction < 1.0 and cancel is not None and cancel.is_set():
                raise Cancelled()
    except StopIteration as stop:
        return stop.value
    finally:
        steps.close()
