"""A seeded mutation corpus of hostile inputs, and the rule every CLI run on one must keep.

Issue 13: a file is untrusted.  For each supported input format one or two
real files from ``../shared/data`` (and a healthy 3-second take) are cut to a
few hundred lines, so a CLI run on a mutant takes well under a second, and
then mutated: truncated, bytes flipped, lines deleted, duplicated or swapped,
numbers replaced by special ones (nan, inf, 1e308, -0, ``1_000``, full-width
digits), header values made absurd (Frame Time, Frames, channel counts,
timestamps, a take's rate and body count), a BOM, CRLF, a very long line.
Take mutants also get structure-aware changes with their checksums made good
again (a NaN time, a state of 7, a coordinate of 1e20 m), since a random flip
in a take only ever meets a checksum.  The same seed gives the same mutants.

Each mutant is run through ``dancecap info``, ``convert`` and ``check`` in a
subprocess with a 1 GB address-space limit and a 10 s timeout, and
:func:`judge` states the rule (:data:`RULE`).  Used by ``tests/test_fuzz.py``
(a modest number per format) and ``benchmarks/fuzz_report.py`` (many, with
counts and the failing mutants saved).
"""

from __future__ import annotations

import functools
import json
import os
import random
import re
import resource
import shutil
import struct
import subprocess
import sys
import tempfile
import threading
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data"
HOSTILE = REPO.parent / "shared" / "repro-hostile"

# the dancecap under test (``fuzz_report.py --code``: e.g. a ``git archive`` of a commit)
CODE = Path(os.environ.get("DANCECAP_FUZZ_CODE", REPO))

TIMEOUT_S = 10.0
MEMORY_LIMIT_BYTES = 2**30

RULE = ("exit 0 or 2; on 2 exactly one stderr line that is not a 'dancecap: warning:' line, "
        "naming a file of the command, and no file left in the output folder; no traceback and "
        "no RuntimeWarning ever; under 10 s and 1 GB; exit 0 of convert only with BVH files that "
        "pass 'dancecap check OUT --against INPUT', exit 0 of record only with a take that opens")

# dancecap's own centimetre BVH (made from the take by ``dancecap convert``): checkable against it
OWN_BVH = "r_demo3s_dancer1.bvh"
DEMO_TAKE = HOSTILE / "r_demo3s.ktake"

# format -> (source files relative to DATA (or HOSTILE for the take), lines kept)
SOURCES: dict[str, tuple[tuple[str, ...], int]] = {
    "bvh": (("cmu-bvh-subject131/131_01.bvh", "cmu-bvh-salsa-scaled/60_10_scaled.bvh",
             "r_demo3s_dancer1.bvh"), 120),
    "utkinect": (("utkinect-action3d/joints_s01_e01.txt",), 200),
    "msrc12": (("msrc-12/P1_1_1_p06.csv",), 200),
    "msr_action3d": (("msr-action3d/a01_s01_e01_skeleton3D.txt",), 400),
    "precog": (("precog-2016/Seq1_1.csv",), 120),
    "keraal": (("keraal/G3-Kinect-CTK-P1T1-Unknown-C-0.txt",), 100),
    "keraal_vicon": (("keraal/G3-Vicon-CTK-P1T1-Unknown-C-0.txt",), 100),
    "labanotation": (("labanotation-kinect2/Ges01_wavehand.csv",), 100),
    "ktake": (("r_demo3s.ktake",), 0),
}
FORMATS = tuple(SOURCES)

SPECIAL_NUMBERS = ("nan", "NaN", "inf", "-inf", "Infinity", "1e308", "-1e308", "1e309", "1e20",
                   "-1e38", "1e-320", "-0", "1_000", "１２", "0x10", "", "1e", "--1", "+-0",
                   "9" * 400)
ABSURD_TIMES = ("0", "-1", "1e-9", "1e-300", "3600", "1e30", "1e308", "nan", "inf", "-0")
ABSURD_COUNTS = ("0", "-5", "1000000000", "99999999999999999999", "1e9", "abc", "2.5", "-0")

_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


@dataclass(frozen=True)
class Mutant:
    fmt: str
    source: str           # the file it was made from
    name: str             # file name to save it under (the source's, so nothing hints)
    mutation: str         # what was done, for the report
    data: bytes


# ------------------------------------------------------------------ the bases

def source_path(rel: str) -> Path:
    if rel == OWN_BVH:
        return DEMO_TAKE
    return HOSTILE / rel if rel.endswith(".ktake") else DATA / rel


@functools.lru_cache(maxsize=None)
def _own_bvh() -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        r = run_cli("convert", [str(DEMO_TAKE), "-o", f"{tmp}/"], Path(tmp))
        written = Path(tmp) / OWN_BVH
        if r.returncode != 0 or not written.is_file():
            raise RuntimeError(f"{DEMO_TAKE} does not convert: {r.stderr.strip()}")
        return written.read_bytes()


def available(fmt: str) -> bool:
    return all(source_path(rel).is_file() for rel in SOURCES[fmt][0])


def base_bytes(fmt: str, rel: str) -> bytes:
    """The source file cut to a few hundred lines (still a valid file)."""
    data = _own_bvh() if rel == OWN_BVH else source_path(rel).read_bytes()
    keep = SOURCES[fmt][1]
    if fmt == "ktake":
        return data
    lines = data.splitlines(keepends=True)
    if fmt == "bvh":
        motion = next(i for i, line in enumerate(lines) if line.strip().upper() == b"MOTION")
        head, frames = lines[:motion + 3], lines[motion + 3:motion + 3 + keep]
        head[motion + 1] = b"Frames: %d\n" % len(frames)
        return b"".join(head + frames)
    if fmt == "msr_action3d":
        keep -= keep % 20  # 20 joint lines per frame
    return b"".join(lines[:keep])


# ------------------------------------------------------------- text mutations

def _lines(data: bytes) -> list[bytes]:
    return data.splitlines(keepends=True)


def _replace_number(rng: random.Random, data: bytes, values: tuple[str, ...],
                    start: int = 0) -> tuple[bytes, str]:
    spans = [m.span() for m in _NUMBER.finditer(data, start)]
    if not spans:
        return data, "no number to replace"
    a, b = rng.choice(spans)
    new = rng.choice(values)
    return data[:a] + new.encode() + data[b:], f"number at byte {a} {data[a:b].decode()!r} -> {new!r}"


def _text_mutation(rng: random.Random, fmt: str, data: bytes) -> tuple[bytes, str]:
    lines = _lines(data)
    body = 0
    if fmt == "bvh":
        body = next(i for i, line in enumerate(lines) if line.strip().upper() == b"MOTION")
    kind = rng.choice(("truncate", "flip", "delete_lines", "duplicate_lines", "swap_lines",
                       "special_number", "special_number", "absurd_header", "absurd_header",
                       "bom", "crlf", "long_line", "nul", "blank_lines", "first_column"))
    n = len(lines)
    if kind == "truncate":
        cut = rng.randrange(len(data))
        return data[:cut], f"truncated at byte {cut} of {len(data)}"
    if kind == "flip":
        out = bytearray(data)
        where = sorted(rng.randrange(len(out)) for _ in range(rng.randint(1, 6)))
        for i in where:
            out[i] = rng.randrange(256)
        return bytes(out), f"bytes replaced at {where}"
    if kind == "delete_lines":
        i = rng.randrange(n)
        k = rng.randint(1, 3)
        return b"".join(lines[:i] + lines[i + k:]), f"lines {i + 1}-{i + k} deleted"
    if kind == "duplicate_lines":
        i = rng.randrange(n)
        k = rng.randint(1, 3)
        return b"".join(lines[:i + k] + lines[i:i + k] + lines[i + k:]), \
            f"lines {i + 1}-{i + k} duplicated"
    if kind == "swap_lines":
        i, j = sorted(rng.sample(range(n), 2))
        lines[i], lines[j] = lines[j], lines[i]
        return b"".join(lines), f"lines {i + 1} and {j + 1} swapped"
    if kind == "special_number":
        return _replace_number(rng, data, SPECIAL_NUMBERS)
    if kind == "absurd_header":
        return _absurd_header(rng, fmt, lines, body)
    if kind == "bom":
        return b"\xef\xbb\xbf" + data, "UTF-8 BOM in front"
    if kind == "crlf":
        return data.replace(b"\n", b"\r\n"), "CRLF line endings"
    if kind == "long_line":
        i = rng.randrange(body, n)
        line = lines[i].rstrip(b"\r\n") + b" "
        long = line * max(2, rng.choice((100_000, 1_000_000)) // len(line)) + b"\n"
        return b"".join(lines[:i] + [long] + lines[i + 1:]), \
            f"line {i + 1} repeated to {len(long)} bytes on one line"
    if kind == "nul":
        i = rng.randrange(len(data))
        return data[:i] + b"\0" + data[i:], f"NUL inserted at byte {i}"
    if kind == "blank_lines":
        i = rng.randrange(n)
        return b"".join(lines[:i] + [b"\n", b"  \n"] + lines[i:]), f"blank lines before line {i + 1}"
    # first_column: a frame's index or timestamp thrown far off
    i = rng.randrange(body + (3 if fmt == "bvh" else 0), n)
    line = lines[i]
    m = _NUMBER.search(line)
    if m is None:
        return data, "no number on the line"
    new = rng.choice(("1000000000", "-1", "0", "1e300", "nan", "4294967296", "-9999999999"))
    lines[i] = line[:m.start()] + new.encode() + line[m.end():]
    return b"".join(lines), f"line {i + 1}: first number {m.group().decode()!r} -> {new!r}"


def _absurd_header(rng: random.Random, fmt: str, lines: list[bytes],
                   body: int) -> tuple[bytes, str]:
    if fmt == "bvh":
        choice = rng.choice(("frame_time", "frames", "channels", "offset", "joint_name"))
        if choice == "frame_time":
            new = rng.choice(ABSURD_TIMES)
            lines[body + 2] = b"Frame Time: " + new.encode() + b"\n"
            return b"".join(lines), f"Frame Time: {new}"
        if choice == "frames":
            new = rng.choice(ABSURD_COUNTS)
            lines[body + 1] = b"Frames: " + new.encode() + b"\n"
            return b"".join(lines), f"Frames: {new}"
        if choice == "channels":
            idx = [i for i in range(body) if b"CHANNELS" in lines[i]]
            i = rng.choice(idx)
            new = rng.choice(ABSURD_COUNTS)
            lines[i] = re.sub(rb"CHANNELS\s+\S+", b"CHANNELS " + new.encode(), lines[i])
            return b"".join(lines), f"line {i + 1}: CHANNELS {new}"
        if choice == "offset":
            idx = [i for i in range(body) if b"OFFSET" in lines[i]]
            i = rng.choice(idx)
            data, what = _replace_number(rng, lines[i], SPECIAL_NUMBERS)
            lines[i] = data
            return b"".join(lines), f"line {i + 1} OFFSET: {what}"
        idx = [i for i in range(body) if re.search(rb"\bJOINT\b", lines[i])]
        i = rng.choice(idx)
        new = rng.choice(("LH\u00fcfte", "a b", "", "x" * 5000, "\u202eevil", "Hips"))
        lines[i] = re.sub(rb"JOINT\s+\S+", b"JOINT " + new.encode(), lines[i])
        return b"".join(lines), f"line {i + 1}: joint renamed {new[:20]!r}"
    # datasets: the first line carries the count or layout the sniffer judges by
    i = rng.randrange(min(3, len(lines)))
    data, what = _replace_number(rng, lines[i], ABSURD_COUNTS + ABSURD_TIMES)
    lines[i] = data
    return b"".join(lines), f"line {i + 1}: {what}"


# ------------------------------------------------------------- take mutations

def _take_parts(data: bytes) -> tuple[dict, int, np.dtype]:
    length = struct.unpack_from("<I", data, 10)[0]
    header = json.loads(data[14:14 + length])
    layout = [(f[0], f[1]) if len(f) < 3 else (f[0], f[1], tuple(f[2])) for f in header["layout"]]
    data_offset = -(-(14 + length + 4) // 4096) * 4096
    return header, data_offset, np.dtype(layout)


def _with_header(data: bytes, header: dict, data_offset: int) -> bytes:
    text = json.dumps(header).encode()
    head = data[:10] + struct.pack("<I", len(text)) + text
    head += struct.pack("<I", zlib.crc32(head))
    if len(head) > data_offset:
        return head + data[data_offset:]  # the layout moves: damage of its own
    return head + bytes(data_offset - len(head)) + data[data_offset:]


def _take_mutation(rng: random.Random, data: bytes, base: bytes) -> tuple[bytes, str]:
    """One mutation of ``data``, a take made from ``base`` (whose layout it is cut by)."""
    header, offset, dtype = _take_parts(base)
    if data != base:
        try:
            header = _take_parts(data)[0]
        except (ValueError, KeyError, IndexError, TypeError, struct.error):
            pass  # damaged by the mutation before: the base's header, this file's records
    n = max(0, (len(data) - offset) // dtype.itemsize)
    kind = "truncate" if n < 2 else rng.choice(("truncate", "flip_header", "flip_record", "header_value", "header_value",
                       "record_field", "record_field", "record_field", "delete_record",
                       "duplicate_record", "swap_records"))
    if kind == "truncate":
        cut = rng.randrange(len(data))
        return data[:cut], f"truncated at byte {cut} of {len(data)}"
    if kind in ("flip_header", "flip_record"):
        lo, hi = (0, offset) if kind == "flip_header" else (offset, len(data))
        out = bytearray(data)
        where = sorted(rng.randrange(lo, hi) for _ in range(rng.randint(1, 4)))
        for i in where:
            out[i] ^= 1 << rng.randrange(8)
        return bytes(out), f"bits flipped at {where} (checksums left as they were)"
    if kind == "header_value":
        key, values = rng.choice((
            ("fps_nominal", (1e-300, 1e308, 0, -30, float("nan"), float("inf"), "30", None)),
            ("max_bodies", (0, -1, 1000000, 2**40, 3, "2")),
            ("record_size", (0, 8, 2**40, -576)),
            ("version", (0, 2, 99)),
            ("gravity", ([0, float("nan"), 0], [1e308, 0, 0], "down")),
            ("frame_values", (["x"] * 5000, [1, 2])),
            ("title", ("\x1b[31mred\x1b[0m\r\0", "x" * 100000, "\u202e")),
        ))
        value = rng.choice(values)
        if key == "title":
            header["meta"]["title"] = value
        else:
            header[key] = value
        shown = repr(value)[:40]
        return _with_header(data, header, offset), f"header {key} = {shown} (header CRC made good)"
    records = np.frombuffer(data, dtype=dtype, count=n, offset=offset).copy()
    if kind == "record_field":
        i = rng.randrange(n)
        field_name, values = rng.choice((
            ("time_s", (float("nan"), float("inf"), -1.0, 1e9, 1e308, 0.0)),
            ("index", (0, 2**32 - 1, i + 1000)),
            ("states", (7, -1, 127)),
            ("positions_m", (1e20, 1e38, float("nan"), float("inf"), -0.0)),
            ("body_ids", (2**64 - 1, 0)),
            ("floor_planes", (float("nan"), 1e30)),
        ))
        if field_name not in records.dtype.names:
            field_name, values = "time_s", (float("nan"),)
        value = rng.choice(values)
        arr = records[field_name]
        if arr.ndim == 1:
            arr[i] = value
        else:
            flat = arr[i].reshape(-1)
            flat[rng.randrange(flat.size)] = value
            arr[i] = flat.reshape(arr[i].shape)
        raw = bytearray(records.tobytes())
        start = i * dtype.itemsize
        crc_at = dtype.fields["crc"][1]
        struct.pack_into("<I", raw, start + crc_at, zlib.crc32(raw[start:start + crc_at]))
        return data[:offset] + bytes(raw), f"record {i}: {field_name} = {value!r} (CRC made good)"
    i = rng.randrange(n)
    if kind == "delete_record":
        records = np.delete(records, i)
        return data[:offset] + records.tobytes(), f"record {i} deleted"
    if kind == "duplicate_record":
        records = np.insert(records, i, records[i])
        return data[:offset] + records.tobytes(), f"record {i} duplicated"
    j = rng.randrange(n)
    records[[i, j]] = records[[j, i]]
    return data[:offset] + records.tobytes(), f"records {i} and {j} swapped"


# ------------------------------------------------------------------ the corpus

def mutants(fmt: str, count: int, seed: int = 13) -> list[Mutant]:
    """``count`` mutants of ``fmt``'s sources, the same for the same seed."""
    out = []
    rels = SOURCES[fmt][0]
    bases = {rel: base_bytes(fmt, rel) for rel in rels}
    for k in range(count):
        rng = random.Random(f"{seed}:{fmt}:{k}")
        rel = rels[k % len(rels)]
        data, what = bases[rel], []
        for _ in range(1 if rng.random() < 0.8 else 2):
            if fmt == "ktake":
                data, step = _take_mutation(rng, data, bases[rel])
            else:
                data, step = _text_mutation(rng, fmt, data)
            what.append(step)
        out.append(Mutant(fmt, rel, Path(rel).name, "; ".join(what), data))
    return out


# -------------------------------------------------------------- running the CLI

@dataclass
class Run:
    command: str          # the subcommand
    argv: list[str]
    returncode: int
    stdout: str
    stderr: str
    seconds: float
    maxrss_bytes: int
    timed_out: bool


@dataclass
class Verdict:
    mutant: Mutant
    runs: list[Run] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


def run_cli(command: str, args: list[str], cwd: Path) -> Run:
    """``python -m app.cli COMMAND ARGS`` in a subprocess under the limits; its own rusage."""
    argv = [sys.executable, "-m", "app.cli", command, *args]
    # Warnings shown, numpy's too (app.cli.SHOW_NUMPY_WARNINGS): the rule's "no RuntimeWarning"
    # finds each at its source instead of trusting the CLI's filter.
    env = {**os.environ, "PYTHONPATH": str(CODE), "QT_QPA_PLATFORM": "offscreen",
           "PYTHONWARNINGS": "default", "DANCECAP_SHOW_NUMPY_WARNINGS": "1"}
    env.pop("PYTHONHASHSEED", None)
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        start = time.monotonic()
        proc = subprocess.Popen(argv, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=err, preexec_fn=_limit_memory)
        killed = threading.Event()

        def kill() -> None:
            killed.set()
            proc.kill()

        timer = threading.Timer(TIMEOUT_S, kill)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
            timer.join()
        seconds = time.monotonic() - start
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return Run(command, argv[3:], proc.returncode,
                   out.read().decode("utf-8", "replace"), err.read().decode("utf-8", "replace"),
                   seconds, usage.ru_maxrss * 1024, killed.is_set())


def _profile(fmt: str) -> list[str]:
    """convert's profile option: skeletons other than the Kinect's have no HumanIK names."""
    return ["--profile", "kinect"] if fmt in ("bvh", "keraal_vicon") else []


def _error_lines(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if not line.startswith("dancecap: warning:")]


def _judge_run(run: Run, names: list[str], out_dir: Path | None) -> list[str]:
    what = f"{run.command} {' '.join(run.argv[1:])}"
    bad = []
    if run.timed_out:
        bad.append(f"{what}: over {TIMEOUT_S:.0f} s (killed)")
    elif run.returncode not in (0, 2):
        bad.append(f"{what}: exit {run.returncode}")
    if "Traceback" in run.stderr or "Traceback" in run.stdout:
        last = run.stderr.strip().splitlines()[-1:] or [""]
        bad.append(f"{what}: traceback ({last[0][:160]})")
    if "RuntimeWarning" in run.stderr:
        bad.append(f"{what}: a RuntimeWarning reached stderr")
    if run.maxrss_bytes > MEMORY_LIMIT_BYTES:
        bad.append(f"{what}: {run.maxrss_bytes / 2**20:.0f} MB")
    if run.returncode == 2:
        lines = _error_lines(run.stderr)
        if len(lines) != 1:
            bad.append(f"{what}: {len(lines)} error lines on exit 2: {lines[:3]!r}")
        elif not any(name in lines[0] for name in names):
            bad.append(f"{what}: the error names no file of the command: {lines[0][:160]!r}")
        if out_dir is not None:
            left = [p.name for p in out_dir.iterdir()]
            if left:
                bad.append(f"{what}: exit 2 left {left} in the output folder")
    return bad


def judge(mutant: Mutant, work: Path, good_bvh: dict[str, Path]) -> Verdict:
    """Run ``info``, ``convert`` (and ``check`` of each BVH written), ``check`` and ``record``
    (and ``info`` of the take) on the mutant."""
    verdict = Verdict(mutant)
    work.mkdir(parents=True, exist_ok=True)
    path = work / mutant.name
    path.write_bytes(mutant.data)
    names = [mutant.name, Path(mutant.name).stem]
    profile = _profile(mutant.fmt)

    def run(command: str, args: list[str], out_dir: Path | None = None,
            extra: list[str] = ()) -> Run:
        r = run_cli(command, args, work)
        verdict.runs.append(r)
        verdict.failures.extend(_judge_run(r, names + list(extra), out_dir))
        return r

    run("info", [str(path)])
    out = work / "out"
    out.mkdir()
    converted = run("convert", [str(path), *profile, "-o", f"{out}/"], out_dir=out)
    if converted.returncode == 0:
        written = sorted(out.glob("*.bvh"))
        if not written:
            verdict.failures.append("convert: exit 0 and no BVH file written")
        for bvh in written:
            checked = run("check", [str(bvh), "--against", str(path)], extra=[bvh.name])
            if checked.returncode != 0:
                verdict.failures.append(
                    f"convert: exit 0 but its {bvh.name} fails check (exit "
                    f"{checked.returncode}: {_error_lines(checked.stderr)[-1:]})")
    if mutant.fmt == "bvh":
        # the mutant as the BVH measured, against the take (dancecap's own BVH was made from it)
        run("check", [str(path), "--against", str(DEMO_TAKE)], extra=[DEMO_TAKE.name])
    else:
        good = good_bvh[mutant.source]
        run("check", [str(good), "--against", str(path)], extra=[good.name])
    # A take recorded from the mutant (a replay): refused in one line leaving nothing, or a
    # take that opens.
    takes = work / "takes"
    takes.mkdir()
    take = takes / "copy.ktake"
    recorded = run("record", ["--source", str(path), "--seconds", "1", "--speed", "max", "-o",
                              str(take)], out_dir=takes, extra=[take.name])
    if recorded.returncode == 0:
        if not take.is_file():
            verdict.failures.append("record: exit 0 and no take written")
        elif run("info", [str(take)], extra=[take.name]).returncode != 0:
            verdict.failures.append(f"record: exit 0 but {take.name} does not open")
    return verdict


def good_outputs(fmt: str, folder: Path) -> dict[str, Path]:
    """Each source's cut base converted to BVH (what ``check`` of a mutant input measures)."""
    out = {}
    for rel in SOURCES[fmt][0]:
        sub = folder / f"base_{fmt}_{len(out)}"
        (sub / "out").mkdir(parents=True)
        src = sub / Path(rel).name
        src.write_bytes(base_bytes(fmt, rel))
        profile = _profile(fmt)
        r = run_cli("convert", [str(src), *profile, "-o", f"{sub / 'out'}/"], sub)
        written = sorted((sub / "out").glob("*.bvh"))
        if r.returncode != 0 or not written:
            raise RuntimeError(f"the base of {rel} does not convert: {r.stderr.strip()}")
        out[rel] = written[0]
    return out


def run_corpus(fmt: str, count: int, folder: Path, *, seed: int = 13,
               workers: int = 2) -> list[Verdict]:
    """Judge ``count`` mutants of ``fmt`` in ``folder``, ``workers`` CLI runs at a time."""
    good = good_outputs(fmt, folder)
    corpus = mutants(fmt, count, seed)
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(lambda km: judge(km[1], folder / f"m{km[0]:04d}", good),
                             enumerate(corpus)))


def save_failure(verdict: Verdict, folder: Path, k: int) -> Path:
    """The failing mutant and what went wrong, for reproduction; returns the mutant's path."""
    sub = folder / f"{verdict.mutant.fmt}_{k:04d}"
    if sub.exists():
        shutil.rmtree(sub)
    sub.mkdir(parents=True)
    path = sub / verdict.mutant.name
    path.write_bytes(verdict.mutant.data)
    (sub / "WHAT.txt").write_text(
        f"format: {verdict.mutant.fmt}\nsource: {verdict.mutant.source}\n"
        f"mutation: {verdict.mutant.mutation}\n\n" + "\n".join(verdict.failures) + "\n")
    return path
