"""Takes for the export and bag tests: one recorded from a real dataset file, and the demo.

``recorded`` is what an archivist would have: a take recorded from MSRC-12
by ``dancecap record`` (so its checksum is in its journal), then described
in the library after the fact (journal edits: a take number, a dancer and
her role, the dance, the place, who recorded it, a licence).  ``takes``
copies it, its journal and the two-dancer demo into a test's own folder.
Import both fixtures into a test module to use them.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from app import cli
from kinect.library import Library, journal_path
from resources import DEMO_TAKE

JOTA = "Jota de Calanda take 3"
SALSA = "Salsa (CMU subjects 60 & 61, take 10)"


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, data_dir) -> Path:
    folder = tmp_path_factory.mktemp("takes")
    take = folder / "p06.ktake"
    assert cli.main(["record", "--source", str(data_dir / "msrc-12" / "P1_1_1_p06.csv"),
                     "--speed", "max", "-o", str(take), "--title", "Jota de Calanda"]) == 0
    with Library(folder) as library:
        library.edit(take, {"take_number": 3, "dancers.1.name": "Ana", "dancers.1.role": "lead",
                            "dance.name": "jota", "place": "Calanda", "recorded_by": "maria",
                            "licence": "CC-BY-4.0"})
    return take


@pytest.fixture
def takes(tmp_path, recorded) -> list[Path]:
    folder = tmp_path / "takes"
    folder.mkdir()
    for src in (recorded, journal_path(recorded), DEMO_TAKE):
        shutil.copy(src, folder / src.name)
    return [folder / recorded.name, folder / DEMO_TAKE.name]
