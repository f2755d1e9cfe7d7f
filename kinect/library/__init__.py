"""The take library: a catalogue of takes, their metadata with its history, and fixity.

- :mod:`kinect.library.metadata`: the archive's fields, their checks, Dublin Core.
- :mod:`kinect.library.journal`: each take's append-only journal (edits, checksums).
- :mod:`kinect.library.fixity`: SHA-256 of files.
- :mod:`kinect.library.catalogue`: the SQLite catalogue of a library folder.
"""

from kinect.library.catalogue import (CATALOGUE_NAME, FIXITY_CHANGED, FIXITY_MISSING, FIXITY_OK,
                                      FIXITY_STATES, FIXITY_UNCHECKED, FIXITY_UNKNOWN, Entry,
                                      Library, VerifyReport, record_written, take_metadata)
from kinect.library.journal import JOURNAL_SUFFIX, journal_path

__all__ = ["CATALOGUE_NAME", "FIXITY_CHANGED", "FIXITY_MISSING", "FIXITY_OK", "FIXITY_STATES",
           "FIXITY_UNCHECKED", "FIXITY_UNKNOWN", "Entry", "JOURNAL_SUFFIX", "Library",
           "VerifyReport", "journal_path", "record_written", "take_metadata"]
