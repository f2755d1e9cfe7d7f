"""Issue 13's fuzz test: every mutant of every format keeps the rule (fuzz_corpus.RULE).

A seeded mutation corpus per format (``tests/fuzz_corpus.py``) goes through
``dancecap info``, ``convert`` and ``check`` in subprocesses with a 1 GB
address-space limit and a 10 s timeout, two at a time.  The default number of
mutants per format keeps the whole file to a few minutes on two cores;
``DANCECAP_FUZZ_MUTANTS`` and ``DANCECAP_FUZZ_SEED`` change it, and
``benchmarks/fuzz_report.py`` runs many with counts.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests import fuzz_corpus
from tests.fuzz_corpus import Run

MUTANTS = int(os.environ.get("DANCECAP_FUZZ_MUTANTS", "10"))
SEED = int(os.environ.get("DANCECAP_FUZZ_SEED", "13"))


# Failures still open at the merge, by format (or "KIND COMMAND" of the file kinds below) and a
# text of the failure line: such a failure is left out of the assertion, and reported as an
# expected failure, only while it is listed here; listing one is the lead's call
# (/work/notes/fuzz_findings.md has each one's reproduction).
KNOWN_OPEN: dict[str, tuple[str, ...]] = {}


@pytest.mark.parametrize("fmt", fuzz_corpus.FORMATS)
def test_every_mutant_keeps_the_rule(fmt, tmp_path):
    if not fuzz_corpus.available(fmt):
        pytest.skip(f"the sources of {fmt} are not in {fuzz_corpus.DATA}")
    verdicts = fuzz_corpus.run_corpus(fmt, MUTANTS, tmp_path, seed=SEED)
    assert len(verdicts) == MUTANTS
    assert all(len(v.runs) >= 4 for v in verdicts)  # info, convert, check, record at least

    def report(pairs):
        return "\n".join(f"{v.mutant.mutation} ({v.mutant.source}):\n  " + "\n  ".join(fails)
                         for v, fails in pairs)

    known = KNOWN_OPEN.get(fmt, ())
    open_ = [(v, [f for f in v.failures if not any(k in f for k in known)]) for v in verdicts]
    broken = [(v, fails) for v, fails in open_ if fails]
    assert not broken, f"{len(broken)} of {len(verdicts)} {fmt} mutants break the rule " \
                       f"({fuzz_corpus.RULE}):\n{report(broken)}"
    tolerated = [(v, v.failures) for v in verdicts if v.failures]
    if tolerated:
        pytest.xfail(f"known open: {len(tolerated)} {fmt} mutants:\n{report(tolerated)}")


@pytest.mark.parametrize("fmt", fuzz_corpus.FORMATS)
def test_the_corpus_is_seeded_and_mutated(fmt):
    if not fuzz_corpus.available(fmt):
        pytest.skip(f"the sources of {fmt} are not in {fuzz_corpus.DATA}")
    first = fuzz_corpus.mutants(fmt, 10, seed=5)
    assert first == fuzz_corpus.mutants(fmt, 10, seed=5)
    assert first != fuzz_corpus.mutants(fmt, 10, seed=6)
    bases = {fuzz_corpus.base_bytes(fmt, rel) for rel in fuzz_corpus.SOURCES[fmt][0]}
    changed = [m for m in first if m.data not in bases]
    assert len(changed) >= 8, [m.mutation for m in first]
    assert all(len(m.data) < 2 * 2**20 for m in first)  # small, so each CLI run is fast


def _run(returncode: int, stderr: str, timed_out: bool = False, rss: int = 50 * 2**20) -> Run:
    return Run("info", ["info", "/tmp/x/F.bvh"], returncode, "", stderr, 0.5, rss, timed_out)


@pytest.mark.parametrize("run, broken", [
    (_run(2, "dancecap: /tmp/x/F.bvh:3: bad number\n"), None),
    (_run(2, "dancecap: warning: F.bvh: units\ndancecap: /tmp/x/F.bvh:3: bad\n"), None),
    (_run(0, "dancecap: warning: F.bvh: units\n"), None),
    (_run(1, "Traceback (most recent call last):\n  ...\nMemoryError\n"), "traceback"),
    (_run(1, "boom\n"), "exit 1"),
    (_run(2, "dancecap: F.bvh: bad\nand more\n"), "2 error lines"),
    (_run(2, ""), "0 error lines"),
    (_run(2, "dancecap: no dancer was tracked\n"), "names no file"),
    (_run(0, "x.py:3: RuntimeWarning: overflow\n"), "RuntimeWarning"),
    (_run(-9, "", timed_out=True), "over 10 s"),
    (_run(0, "", rss=2**31), "2048 MB"),
])
def test_the_rule_catches_what_it_must(run, broken):
    failures = fuzz_corpus._judge_run(run, ["F.bvh", "F"], None)
    if broken is None:
        assert failures == []
    else:
        assert any(broken in f for f in failures), failures


def test_a_failure_left_behind_in_the_output_folder_is_caught(tmp_path):
    (tmp_path / ".F.bvh.123.tmp").write_bytes(b"x")
    failures = fuzz_corpus._judge_run(_run(2, "dancecap: F.bvh: bad\n"), ["F.bvh"], tmp_path)
    assert any("left" in f and ".F.bvh.123.tmp" in f for f in failures), failures


def test_the_cli_runs_under_the_limits(tmp_path):
    """The limits really apply: a child that allocates past 1 GB fails in the child."""
    take = fuzz_corpus.HOSTILE / "r_demo3s.ktake"
    if not take.is_file():
        pytest.skip("r_demo3s.ktake is not in ../shared/repro-hostile")
    r = fuzz_corpus.run_cli("info", [str(take)], tmp_path)
    assert r.returncode == 0, r.stderr
    assert 0 < r.maxrss_bytes < fuzz_corpus.MEMORY_LIMIT_BYTES
    child = subprocess.run(
        [sys.executable, "-c", "bytearray(2 * 2**30)"], capture_output=True,
        preexec_fn=fuzz_corpus._limit_memory)
    assert child.returncode != 0 and b"MemoryError" in child.stderr


def _hostile_kind(kind: str, folder: Path) -> Path:
    """A file of a kind that is not a readable regular file, named like an input."""
    if kind == "fifo":
        path = folder / "x.bvh"
        os.mkfifo(path)
    elif kind == "dev_zero":
        path = folder / "z.bvh"
        path.symlink_to("/dev/zero")
    elif kind == "folder":
        path = folder / "take.ktake"
        path.mkdir()
    elif kind == "dangling":
        path = folder / "gone.txt"
        path.symlink_to(folder / "nowhere.txt")
    elif kind == "empty":
        path = folder / "empty.bvh"
        path.write_bytes(b"")
    elif kind == "unreadable":
        if os.geteuid() == 0:
            pytest.skip("root reads a file of mode 000")
        path = folder / "secret.csv"
        path.write_bytes((fuzz_corpus.DATA / "msrc-12" / "P1_1_1_p06.csv").read_bytes()[:4000])
        path.chmod(0)
    else:  # a name with a newline and bytes that are not UTF-8, and a leading dash
        path = folder / os.fsdecode(b"-odd\nname\xff.txt")
        path.write_bytes(fuzz_corpus.base_bytes("utkinect", fuzz_corpus.SOURCES["utkinect"][0][0]))
    return path


@pytest.mark.parametrize("command", ["info", "convert", "check"])
@pytest.mark.parametrize("kind", ["fifo", "dev_zero", "folder", "dangling", "empty", "unreadable",
                                  "odd_name"])
def test_untrusted_file_kinds_keep_the_rule(kind, command, tmp_path):
    if not fuzz_corpus.DEMO_TAKE.is_file():
        pytest.skip("r_demo3s.ktake is not in ../shared/repro-hostile")
    path = _hostile_kind(kind, tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    args = {"info": [str(path)],
            "convert": [str(path), "--profile", "kinect", "-o", f"{out}/"],
            "check": [str(path), "--against", str(fuzz_corpus.DEMO_TAKE)]}[command]
    if kind == "odd_name":
        args = [a.replace(str(path), os.path.join(".", path.name)) for a in args]
    r = fuzz_corpus.run_cli(command, args, tmp_path)
    # the odd name is escaped when printed: its printable start must be there
    names = ["-odd"] if kind == "odd_name" else [path.name]
    failures = fuzz_corpus._judge_run(r, names, out if command == "convert" else None)
    if kind == "odd_name" and command != "check":
        assert r.returncode == 0 or failures == [], failures
    else:
        assert r.returncode == 2, (r.returncode, r.stderr)
    known = KNOWN_OPEN.get(f"{kind} {command}", ())
    assert [f for f in failures if not any(k in f for k in known)] == [], failures
    if failures:
        pytest.xfail(f"known open: {failures}")
