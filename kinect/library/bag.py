"""Archival packages: takes, their exports and metadata in a BagIt bag.

:func:`make_bag` writes a bag (RFC 8493, made and checked by the Library of
Congress ``bagit`` package) that a repository can ingest without dancecap::

    BAG/
      bagit.txt  bag-info.txt
      manifest-sha256.txt  manifest-sha512.txt  tagmanifest-sha256.txt  tagmanifest-sha512.txt
      data/
        README.txt                      what every file format is (below)
        Jota take 3/
          Jota take 3.ktake             the take, byte for byte
          Jota take 3_dancer1.bvh ...   BVH per dancer
          Jota take 3.csv  Jota take 3.c3d
          metadata.json                 the archive's metadata, Dublin Core, history, files

``bag-info.txt`` has Bagging-Date, Bag-Software-Agent (dancecap and
bagit.py versions), External-Description (what the bag holds, the
takes' titles), Contact-Name (each distinct "recorded by") and
Payload-Oxum.

The exports are made by :mod:`kinect.library.export` in a hidden staging
folder beside the bag (``.BAG.dancecap-partial``): a cancelled or failed
bag keeps what was done there, and the next call resumes from it.  The
bag appears under its name only when it is complete, and every file in it
is then recorded in its take's journal (fixity).
"""

from __future__ import annotations

import json
import os
import shutil
import textwrap
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Iterable

from convert.errors import OutputExists
from convert.fileio import atomic_write, fsync_directory
from convert.pipeline import Cancelled
from convert.timing import dancers
from kinect.errors import KinectError
from kinect.library import formats as fmt_
from kinect.library import journal as journals
from kinect.library.catalogue import record_written, take_metadata
from kinect.library.export import (FORMATS, ExportPlan, Progress, _plan, _read_manifest, _run,
                                   dancecap_version)
from kinect.library.metadata import dublin_core
from kinect.take import open_take, wall_time_iso

METADATA_NAME = "metadata.json"
README_NAME = "README.txt"
BAG_CHECKSUMS = ("sha256", "sha512")
_PAYLOAD = "bag"  # the staging folder's sub-folder that becomes the bag
_STAGING_SUFFIX = ".dancecap-partial"


def make_bag(takes: Iterable[str | os.PathLike], bag_dir: str | os.PathLike, *,
             formats: Iterable[str] = FORMATS, clean: bool = True, bvh_options: dict | None = None,
             force: bool = False, workers: int | None = None, progress: Progress | None = None,
             cancelled: Callable[[], bool] | None = None,
             report: Callable[[str], None] | None = None) -> Path:
    """Export ``takes`` into a new BagIt bag at ``bag_dir``; returns its path.

    ``formats``, ``clean`` and ``bvh_options`` as for
    :func:`kinect.library.export.plan_export`; ``workers``, ``progress``
    and ``cancelled`` as for :func:`kinect.library.export.run_export`.  A
    ``bag_dir`` that exists and is not empty is refused (OutputExists)
    unless ``force``, and even then only an earlier bag is replaced, never
    another folder.  ``report`` hears each warning.  If any take cannot be
    exported, each failure is reported and KinectError raised: no bag is
    made (what was done is kept for the next call).  Cancelled raises
    :class:`convert.pipeline.Cancelled`, likewise resumable.
    """
    tell = report or (lambda line: None)
    bag_dir = Path(bag_dir).absolute()
    _check_target(bag_dir, force)
    staging = bag_dir.with_name(f".{bag_dir.name}{_STAGING_SUFFIX}")
    plan = _plan(takes, staging, formats=formats, clean=clean, bvh_options=bvh_options,
                 folders=_PAYLOAD)
    for line in plan.warnings:
        tell(line)
    if plan.failed:
        for line in plan.failed:
            tell(line)
        raise KinectError(f"{len(plan.failed)} export(s) cannot be made; no bag was made",
                          path=bag_dir)
    # The staging folder is this function's own: what is in the way there is replaced.
    result = _run(plan, force=True, workers=workers, progress=progress, cancelled=cancelled,
                  record=False)
    for line in result.warnings:
        tell(line)
    if result.cancelled:
        raise Cancelled()
    if result.failed:
        for line in result.failed:
            tell(line)
        raise KinectError(f"{len(result.failed)} export(s) failed; no bag was made (run it "
                          "again to finish)", path=bag_dir)
    payload = staging / _PAYLOAD
    _remove_strays(payload, {f.name[len(_PAYLOAD) + 1:] for f in plan.files})
    manifest = _read_manifest(staging)
    infos = _write_metadata(plan, manifest, payload)
    _write_readme(plan, payload / README_NAME)
    if progress is not None:
        progress(len(plan.jobs), len(plan.jobs), "making the bag (checksums of every file)")
    _bag(payload, _bag_info(infos, plan))
    _move_into_place(payload, bag_dir)
    shutil.rmtree(staging, ignore_errors=True)
    _record(plan, bag_dir, tell)
    if progress is not None:
        progress(len(plan.jobs), len(plan.jobs), f"bag complete: {bag_dir}")
    return bag_dir


def _check_target(bag_dir: Path, force: bool) -> None:
    if not bag_dir.exists():
        return
    if not bag_dir.is_dir():
        raise KinectError("exists and is not a folder", path=bag_dir)
    if not any(bag_dir.iterdir()):
        return
    if not force:
        raise OutputExists("exists and is not empty", path=bag_dir)
    if not (bag_dir / "bagit.txt").is_file():
        raise KinectError("is not empty and is not a bag: not replaced, even with force "
                          "(choose an empty or new folder)", path=bag_dir)


def _remove_strays(payload: Path, keep: set[str]) -> None:
    """Files an earlier, different bag left in the staging folder."""
    for root, dirs, files in os.walk(payload, topdown=False):
        for name in files:
            path = Path(root) / name
            if path.relative_to(payload).as_posix() not in keep:
                path.unlink()
        if Path(root) != payload and not any(Path(root).iterdir()):
            Path(root).rmdir()


def _takes(plan: ExportPlan) -> dict[Path, list]:
    """The plan's jobs by take, in the plan's order."""
    by_take: dict[Path, list] = {}
    for job in plan.jobs:
        by_take.setdefault(job.take, []).append(job)
    return by_take


def _write_metadata(plan: ExportPlan, manifest: dict[str, str], payload: Path) -> list[dict]:
    """Each take's metadata.json; returns the metadata of every take."""
    infos = []
    exported_at = wall_time_iso()
    for take, jobs in _takes(plan).items():
        folder = payload / jobs[0].stem
        with open_take(take) as t:
            motion = t.motion
            md, problems = take_metadata(take, motion.meta)
            recording = {"frames": motion.n_frames, "duration_s": round(motion.duration_s, 6),
                         "dancers": len(dancers(motion)), "body_slots": motion.n_bodies,
                         "joint_set": motion.joint_set.name,
                         "joints": list(motion.joint_set.names),
                         "fps_nominal": motion.fps_nominal}
        journal = journals.read(take)
        recorded = journal.files.get(take.name)
        files = []
        for job in jobs:
            for f in job.files:
                files.append({"path": f.path.name, "format": job.format,
                              "sha256": manifest[f.name], "size": f.path.stat().st_size})
        doc = {
            "dancecap_metadata_version": 1,
            "take": {"original_path": str(take),
                     "sha256_when_recorded": recorded.sha256 if recorded else None},
            "metadata": md,
            "dublin_core": dublin_core(md),
            "history": journal.edits,
            "problems": problems,
            "recording": recording,
            "files": files,
            "conversion": ({"clean": plan.clean, **plan.bvh_options}
                           if "bvh" in plan.formats else None),
            "software": {"name": "dancecap", "version": dancecap_version()},
            "exported_at": exported_at,
        }
        with atomic_write(folder / METADATA_NAME, overwrite=True) as out:
            out.write(json.dumps(doc, ensure_ascii=False, indent=2).encode("utf-8"))
        infos.append(md)
    return infos


def _write_readme(plan: ExportPlan, path: Path) -> None:
    o = plan.bvh_options
    paragraphs = [
        "This bag was made by dancecap, which records dance from a Kinect sensor. Each folder "
        "in data/ is one take (a recording), named after its title and take number. Every "
        "file's SHA-256 and SHA-512 are in the bag's manifests; metadata.json in each folder "
        "also lists its files with their SHA-256. Dancers are numbered from 1 (dancer1, "
        "_dancer1, body 1) in the same order in every format. Positions are in the sensor's "
        "camera space: X to the sensor's left, Y up, Z away from the sensor."]
    if "raw" in plan.formats:
        paragraphs.append(
            "NAME.ktake: the take file exactly as recorded (dancecap's take format, version 1): "
            "an 8-byte magic KTAKE\\r\\n\\x1a, a u16 version, a u32 length and a UTF-8 JSON "
            "header (joint set, sensor, nominal rate, start time, metadata as recorded) with its "
            "CRC-32, then from the next multiple of 4096 bytes fixed-size little-endian frame "
            "records (frame index, time in seconds, body ids, positions in metres as float32, "
            "tracking states), each with a CRC-32; the header's \"layout\" gives the record's "
            "fields. dancecap's README (Take files) and kinect/take.py describe it in full; "
            "`dancecap info NAME.ktake` reads it.")
        paragraphs.append(
            "NAME.color.mp4, NAME.webcam.mp4 (when recorded): the sensor's colour images or a "
            "reference webcam, H.264 in fragmented MP4; NAME.depth.mkv: the sensor's depth "
            "images, lossless FFV1 16-bit grey in Matroska, millimetres (0: no reading). Every "
            "video frame's presentation time is the sensor's timestamp of that frame on the "
            "take's clock (the container's dancecap_video tag holds the first frame's time and "
            "the camera's field of view), so video and skeleton play in step; FFmpeg, VLC and "
            "any MP4/Matroska reader play them.")
    if "bvh" in plan.formats:
        profile = {"motionbuilder": "HumanIK joint names, T-pose rest",
                   "kinect": "the sensor's joint names, rest pose from the take"}[o["profile"]]
        cleanup = ("after cleanup (the sensor's left/right swaps, glitches, jitter, tilted floor "
                   "and foot skate repaired)" if plan.clean
                   else "from the recording as it is (no cleanup)")
        paragraphs.append(
            "NAME_dancerK.bvh (NAME.bvh for one dancer): Biovision Hierarchy motion, one file "
            f"per dancer; profile {o['profile']} ({profile}); lengths in {o['units']}; "
            f"{o['fps']:g} frames per second on a uniform grid; rotation channels "
            f"{o['rotation_order']}; solved by the {o['method']} method {cleanup}. Short gaps "
            "are interpolated and long ones held. metadata.json has the settings.")
    if "csv" in plan.formats:
        paragraphs.append(
            "NAME.csv: the joints as recorded, tidy long form, UTF-8, comma-separated, one "
            f"header line ({','.join(fmt_.CSV_COLUMNS)}) and one row per frame, dancer "
            "present in that frame, and joint. time_s: the take's clock in seconds, as recorded "
            "(not resampled); body: the dancer number; joint: the sensor's joint name; x_m, "
            "y_m, z_m: metres with six decimals, empty where the joint was not seen; state: "
            "tracked, inferred (estimated by the sensor) or missing. Reads as is with "
            "pandas.read_csv or R's read.csv (empty numbers become NaN / NA).")
    if "c3d" in plan.formats:
        paragraphs.append(
            "NAME.c3d: the joints as recorded, as C3D points labelled dancerK:JOINT (the "
            "SUBJECTS group has each dancer's label prefix), POINT:UNITS "
            f"{fmt_.C3D_UNITS}, POINT:RATE the sensor's nominal frame rate. Each recorded frame "
            "sits on the C3D frame nearest its time; nothing is interpolated, so a dropped frame "
            "is a frame of missing points. A missing joint has residual -1; tracked and "
            "inferred joints residual 0 (the CSV tells them apart). DANCECAP:FIRST_TIME_S is "
            "the take's time of C3D frame 1; POINT:X_SCREEN +X and Y_SCREEN +Y say Y is up.")
    paragraphs.append(
        "metadata.json: what the archive knows about the take. metadata: title, take_number, "
        "dancers (body slot from 0, name, role), dance (name, tradition, region), place, "
        "recorded_at (ISO 8601 with its UTC offset), recorded_by, notes, rights, licence, "
        "consent, tags, and source and credits (of a recording imported from a dataset); "
        "dublin_core: the same as DCMI terms (dcterms:title, created, contributor, ...); "
        "history: every edit since recording (at, by, changes: path, old, new); problems: "
        "journal lines that could not be used; recording: frames, duration, dancers, joint "
        "set, nominal rate; take: where the take was and its SHA-256 when recorded; files: "
        "each file of the folder with its format, SHA-256 and size; conversion: the BVH "
        "settings; software: the dancecap version; exported_at.")
    text = "\n\n".join(textwrap.fill(p, width=78, break_on_hyphens=False) for p in paragraphs)
    with atomic_write(path, overwrite=True) as out:
        out.write((text + "\n").encode("utf-8"))


def _bag_info(infos: list[dict], plan: ExportPlan) -> dict:
    import bagit

    titles = [md["title"] + (f", take {md['take_number']}" if md["take_number"] else "")
              for md in infos if md["title"]]
    shown = "; ".join(titles[:20]) + (f"; and {len(titles) - 20} more" if len(titles) > 20 else "")
    info = {
        "Bag-Software-Agent": f"dancecap {dancecap_version()} (bagit.py {bagit.VERSION})",
        "External-Description": (f"{len(infos)} dance take(s) recorded with dancecap, with "
                                 f"{', '.join(plan.formats)} exports and metadata.json each; "
                                 "see data/README.txt" + (f". Takes: {shown}" if shown else "")),
    }
    contacts = sorted({md["recorded_by"] for md in infos if md["recorded_by"]})
    if contacts:
        info["Contact-Name"] = contacts
    return info


def _make_bag_in_process(folder: str, info: dict) -> str | None:
    """bagit.make_bag, in a process of its own: it changes the working directory,
    which would move every thread of the app.  Returns an error line or None."""
    import logging

    import bagit

    logging.getLogger("bagit").addHandler(logging.NullHandler())
    logging.getLogger("bagit").propagate = False
    try:
        bagit.make_bag(folder, bag_info=info, checksums=list(BAG_CHECKSUMS))
    except (bagit.BagError, OSError, RuntimeError) as exc:
        return f"{folder}: bagit could not make the bag: {exc}"
    return None


def _bag(payload: Path, info: dict) -> None:
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        error = pool.submit(_make_bag_in_process, str(payload), info).result()
    if error:
        raise KinectError(error)


def _move_into_place(payload: Path, bag_dir: Path) -> None:
    aside = None
    if bag_dir.exists():
        if any(bag_dir.iterdir()):
            aside = bag_dir.with_name(f".{bag_dir.name}.dancecap-old")
            shutil.rmtree(aside, ignore_errors=True)
            os.rename(bag_dir, aside)
        else:
            bag_dir.rmdir()
    os.rename(payload, bag_dir)
    fsync_directory(bag_dir.parent)
    if aside is not None:
        shutil.rmtree(aside)


def _record(plan: ExportPlan, bag_dir: Path, tell: Callable[[str], None]) -> None:
    """Every file of the bag in its take's journal, where it now is."""
    for take, jobs in _takes(plan).items():
        folder = bag_dir / "data" / jobs[0].stem
        kinds = [(f.path.name, job.format) for job in jobs for f in job.files]
        for name, kind in kinds + [(METADATA_NAME, "metadata")]:
            try:
                record_written(take, folder / name, kind)
            except KinectError as exc:
                tell(f"{exc} (the bag is complete; this checksum is not in the take's journal)")


__all__ = ["BAG_CHECKSUMS", "METADATA_NAME", "README_NAME", "make_bag"]
