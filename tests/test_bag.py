"""BagIt packages: a take recorded from a dataset, exported, bagged, validated, a byte
changed, caught."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import bagit
import pytest

from convert.errors import OutputExists
from convert.pipeline import Cancelled
from kinect.errors import KinectError
from kinect.library import Library
from kinect.library import journal as journals
from kinect.library.bag import make_bag
from kinect.library.export import dancecap_version
from tests.export_fixtures import JOTA, SALSA, recorded, takes  # noqa: F401 (fixtures)


@pytest.fixture
def bag(tmp_path, takes) -> Path:
    return make_bag(takes, tmp_path / "bag", workers=2)


def test_the_bag_validates_and_holds_everything(bag, takes, tmp_path):
    bagit.Bag(str(bag)).validate()
    files = sorted(p.relative_to(bag).as_posix() for p in bag.rglob("*") if p.is_file())
    assert files == sorted([
        "bagit.txt", "bag-info.txt", "manifest-sha256.txt", "manifest-sha512.txt",
        "tagmanifest-sha256.txt", "tagmanifest-sha512.txt", "data/README.txt",
        *(f"data/{JOTA}/{n}" for n in (f"{JOTA}.bvh", f"{JOTA}.csv", f"{JOTA}.c3d",
                                        f"{JOTA}.ktake", "metadata.json")),
        *(f"data/{SALSA}/{n}" for n in (f"{SALSA}_dancer1.bvh", f"{SALSA}_dancer2.bvh",
                                         f"{SALSA}.csv", f"{SALSA}.c3d", f"{SALSA}.ktake",
                                         "metadata.json"))])
    assert (bag / "data" / JOTA / f"{JOTA}.ktake").read_bytes() == takes[0].read_bytes()
    # Nothing of the staging folder is left beside the bag.
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "takes"]


def test_bag_info(bag):
    info = bagit.Bag(str(bag)).info
    assert info["Bag-Software-Agent"].startswith(f"dancecap {dancecap_version()} (bagit.py ")
    assert info["Contact-Name"] == "maria"
    assert "2 dance take(s)" in info["External-Description"]
    assert "Jota de Calanda, take 3" in info["External-Description"]
    assert "Bagging-Date" in info and "Payload-Oxum" in info
    assert "Source-Organization" not in info  # not known: left out


def test_metadata_json(bag, takes):
    doc = json.loads((bag / "data" / JOTA / "metadata.json").read_text(encoding="utf-8"))
    md = doc["metadata"]
    assert md["title"] == "Jota de Calanda" and md["take_number"] == 3
    assert md["dancers"] == [{"slot": 0, "name": "Ana", "role": "lead"}]
    assert md["source"].endswith("P1_1_1_p06.csv")  # the dataset it was recorded from
    dc = doc["dublin_core"]
    assert dc["dcterms:title"] == "Jota de Calanda, take 3"
    assert dc["dcterms:contributor"] == ["Ana (lead)"] and dc["dcterms:license"] == "CC-BY-4.0"
    [edit] = doc["history"]
    assert edit["by"] and {c["path"] for c in edit["changes"]} >= {"take_number", "dance.name"}
    folder = bag / "data" / JOTA
    for f in doc["files"]:
        data = (folder / f["path"]).read_bytes()
        assert f["sha256"] == hashlib.sha256(data).hexdigest() and f["size"] == len(data)
    assert {f["format"] for f in doc["files"]} == {"bvh", "csv", "c3d", "raw"}
    recorded = journals.read(takes[0]).files[takes[0].name]
    assert doc["take"]["sha256_when_recorded"] == recorded.sha256
    assert doc["conversion"]["clean"] is True and doc["conversion"]["units"] == "cm"
    assert doc["software"] == {"name": "dancecap", "version": dancecap_version()}
    assert doc["recording"]["dancers"] == 1 and doc["recording"]["joint_set"] == "kinect_v1"


def test_readme_describes_every_format(bag):
    text = (bag / "data" / "README.txt").read_text(encoding="utf-8")
    for needle in ("NAME.ktake", "NAME_dancerK.bvh", "time_s,body,joint,x_m,y_m,z_m,state",
                   "POINT:UNITS mm", "dancerK:JOINT", "metadata.json", "dublin_core"):
        assert needle in text


@pytest.mark.parametrize("target", [f"data/{JOTA}/{JOTA}.csv", f"data/{SALSA}/metadata.json"])
def test_a_changed_byte_fails_validation(bag, target):
    path = bag / target
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    path.write_bytes(bytes(data))
    with pytest.raises(bagit.BagValidationError) as info:
        bagit.Bag(str(bag)).validate()
    assert any(Path(d.path).name == path.name for d in info.value.details)


def test_the_bag_is_in_the_takes_fixity(bag, takes):
    kinds = {Path(r.path).relative_to(bag).as_posix(): r.kind
             for r in journals.read(takes[1]).files.values() if r.path.startswith(str(bag))}
    assert kinds[f"data/{SALSA}/{SALSA}.ktake"] == "raw"
    assert kinds[f"data/{SALSA}/metadata.json"] == "metadata"
    assert len(kinds) == 6
    csv_file = bag / "data" / SALSA / f"{SALSA}.csv"
    csv_file.write_bytes(csv_file.read_bytes()[:-1])
    with Library(takes[1].parent) as library:
        assert library.verify().changed == [csv_file]


def test_an_existing_folder_is_refused_unless_an_earlier_bag_and_force(tmp_path, takes, bag):
    with pytest.raises(OutputExists, match="exists and is not empty"):
        make_bag(takes[1:], bag, formats=["raw"])
    other = tmp_path / "other"
    other.mkdir()
    (other / "mine.txt").write_text("mine")
    with pytest.raises(KinectError, match="not a bag: not replaced, even with force"):
        make_bag(takes[1:], other, formats=["raw"], force=True)
    assert (other / "mine.txt").read_text() == "mine"
    again = make_bag(takes[1:], bag, formats=["raw"], force=True, workers=1)
    bagit.Bag(str(again)).validate()
    assert sorted(p.name for p in (bag / "data").iterdir()) == ["README.txt", SALSA]
    empty = tmp_path / "empty"
    empty.mkdir()
    bagit.Bag(str(make_bag(takes[1:], empty, formats=["csv"], workers=1))).validate()


def test_a_failing_take_makes_no_bag(tmp_path, takes):
    bad = takes[0].parent / "bad.ktake"
    bad.write_bytes(b"not a take at all")
    lines = []
    with pytest.raises(KinectError, match="no bag was made"):
        make_bag([*takes, bad], tmp_path / "bag", formats=["raw"], report=lines.append)
    assert len(lines) == 1 and str(bad) in lines[0]
    assert not (tmp_path / "bag").exists()


def test_a_cancelled_bag_resumes(tmp_path, takes):
    done = []
    with pytest.raises(Cancelled):
        make_bag(takes, tmp_path / "bag", formats=["csv", "raw"], workers=1,
                 progress=lambda d, t, m: done.append(d), cancelled=lambda: max(done) >= 1)
    assert not (tmp_path / "bag").exists()
    messages = []
    bag = make_bag(takes, tmp_path / "bag", formats=["csv", "raw"], workers=1,
                   progress=lambda d, t, m: messages.append(m))
    assert messages[0] == "exporting 3 files on 1 worker process(es)"  # 4 less the one done
    bagit.Bag(str(bag)).validate()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag", "takes"]


def test_cli_bag(tmp_path, takes, monkeypatch, capsys):
    from tests.test_export import _main

    out = tmp_path / "bag"
    assert _main(["export", *map(str, takes), "--bag", str(out), "--format", "raw,csv",
                  "--workers", "1"], monkeypatch) == 0
    assert capsys.readouterr().err.splitlines()[-1] == (
        f"made the bag {out} (bagit.py --validate checks it)")
    bagit.Bag(str(out)).validate()
    assert _main(["export", str(takes[0]), "--bag", str(out)], monkeypatch) == 2
    assert capsys.readouterr().err.strip() == (
        f"dancecap: {out}: exists and is not empty (use --force to replace an earlier bag there)")
