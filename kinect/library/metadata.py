"""What an archive says about a take: the fields, their checks, and Dublin Core.

A take's catalogue metadata is one JSON-able dict of these fields (every
field always present, "" or [] when unknown)::

    {"title": "Jota de Calanda", "take_number": 3,
     "dancers": [{"slot": 0, "name": "Ana", "role": "lead"},
                 {"slot": 1, "name": "Luis", "role": "follow"}],
     "dance": {"name": "jota", "tradition": "Aragonese folk", "region": "Calanda, Aragon"},
     "place": "Studio 2, Zaragoza", "recorded_at": "2026-12-15T09:30:12.345+01:00",
     "recorded_by": "maria", "notes": "", "rights": "(c) 2026 Fundacion X",
     "licence": "CC-BY-4.0", "consent": "Both dancers signed form C-12",
     "tags": ["festival", "duet"], "source": "", "credits": ""}

``dancers`` has one entry per body slot that has a name or role (``slot``
0-based, as in the take).  ``source`` and ``credits`` say where an imported
recording came from and whom it credits (a take recorded from a dataset
file keeps them here, apart from the take's own notes).

:func:`from_take_meta` maps a take header's ``meta`` (what the recorder
wrote) onto these fields; edits then change fields by a path (``title``,
``dance.name``, ``dancers.2.role`` with the dancer numbered from 1 as the
BVH files are, ``tags``) through :func:`apply_change`, which checks the
value and says what it replaced.  :func:`dublin_core` maps the fields to
DCMI terms where one exists.
"""

from __future__ import annotations

import copy
import unicodedata
from datetime import datetime

from kinect.errors import KinectError

TEXT_FIELDS = ("title", "place", "recorded_at", "recorded_by", "notes", "rights", "licence",
               "consent", "source", "credits")
DANCE_KEYS = ("name", "tradition", "region")
DANCER_KEYS = ("name", "role")
FIELDS = ("title", "take_number", "dancers", "dance", "place", "recorded_at", "recorded_by",
          "notes", "rights", "licence", "consent", "tags", "source", "credits")
# Bounds that keep a damaged or hostile file from growing the catalogue without limit.
MAX_TEXT = 10_000
MAX_TAGS = 100
MAX_DANCERS = 255


def empty() -> dict:
    """Metadata with every field present and nothing known."""
    md = {f: "" for f in TEXT_FIELDS}
    md.update(take_number=None, dancers=[], dance={k: "" for k in DANCE_KEYS}, tags=[])
    return {f: md[f] for f in FIELDS}


def _text(value, where: str) -> str:
    if not isinstance(value, str):
        raise KinectError(f"{where} must be text, got {type(value).__name__}")
    value = value.strip()
    if len(value) > MAX_TEXT:
        raise KinectError(f"{where} is longer than {MAX_TEXT} characters")
    # Control characters would reach terminals and file names; line breaks are notes' own.
    if any(unicodedata.category(c) == "Cc" and c not in "\n\t" for c in value):
        raise KinectError(f"{where} contains control characters")
    return value


def _escaped(value: str) -> str:
    """Text another writer put in a take that :func:`_text` refuses, kept readable: control
    characters written as escapes (``\\x1b``), cut to MAX_TEXT characters."""
    value = "".join(c if unicodedata.category(c) != "Cc" or c in "\n\t"
                    else c.encode("unicode_escape").decode("ascii") for c in value.strip())
    return value[:MAX_TEXT]


def _recorded_at(value: str, where: str) -> str:
    value = _text(value, where)
    if value:
        try:
            when = datetime.fromisoformat(value)
        except ValueError:
            raise KinectError(f"{where} must be an ISO 8601 date and time, got {value!r:.40}") from None
        if when.tzinfo is None:
            raise KinectError(f"{where} needs its UTC offset (e.g. 2026-12-15T09:30+01:00), "
                              f"got {value!r:.40}")
    return value


def _tags(value, where: str) -> list[str]:
    if isinstance(value, str):
        value = value.split(",")
    if not isinstance(value, list):
        raise KinectError(f"{where} must be a list of tags or comma-separated text")
    tags: list[str] = []
    for tag in value:
        tag = _text(tag, where)
        if tag and tag not in tags:
            tags.append(tag)
    if len(tags) > MAX_TAGS:
        raise KinectError(f"{where}: more than {MAX_TAGS} tags")
    return tags


def _take_number(value, where: str) -> int | None:
    if value is None or value == "":
        return None
    if isinstance(value, str) and value.strip().isascii() and value.strip().isdigit():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1_000_000:
        raise KinectError(f"{where} must be a whole number from 1, got {value!r:.40}")
    return value


def _dancers(value, where: str) -> list[dict]:
    if not isinstance(value, list) or len(value) > MAX_DANCERS:
        raise KinectError(f"{where} must be a list of at most {MAX_DANCERS} dancers")
    out = {}
    for d in value:
        if not isinstance(d, dict) or not isinstance(d.get("slot"), int) or not (
                0 <= d["slot"] < MAX_DANCERS):
            raise KinectError(f"{where}: each dancer needs a body slot from 0")
        entry = {"slot": d["slot"], **{k: _text(d.get(k, ""), f"{where} {k}") for k in DANCER_KEYS}}
        if entry["name"] or entry["role"]:
            out[entry["slot"]] = entry
    return [out[s] for s in sorted(out)]


def _dance(value, where: str) -> dict:
    if isinstance(value, str):
        value = {"name": value}
    if not isinstance(value, dict) or set(value) - set(DANCE_KEYS):
        raise KinectError(f"{where} must have only {', '.join(DANCE_KEYS)}")
    return {k: _text(value.get(k, ""), f"{where}.{k}") for k in DANCE_KEYS}


def check_field(field: str, value):
    """``value`` checked and normalised for ``field``; KinectError naming the field."""
    if field == "take_number":
        return _take_number(value, field)
    if field == "dancers":
        return _dancers(value, field)
    if field == "dance":
        return _dance(value, field)
    if field == "tags":
        return _tags(value, field)
    if field == "recorded_at":
        return _recorded_at(value, field)
    if field in TEXT_FIELDS:
        return _text(value, field)
    raise KinectError(f"{field!r} is not a metadata field (fields: {', '.join(FIELDS)}, "
                      f"dance.name, dance.tradition, dance.region, dancers.N.name, dancers.N.role)")


def from_take_meta(meta: dict) -> dict:
    """The catalogue metadata a take header's ``meta`` implies.

    Unreadable values are left out (a take from an older or foreign writer
    still gets a row); ``body_names`` become dancers, ``start_time`` the
    recording time, and a replayed recording's own title and credits
    (``recorded_from``) the source and credits.
    """
    md = empty()
    for field in FIELDS:
        if field in meta and field != "dancers":
            try:
                md[field] = check_field(field, meta[field])
            except KinectError:
                if field in TEXT_FIELDS and field != "recorded_at" and isinstance(meta[field], str):
                    md[field] = _escaped(meta[field])
    if not md["recorded_at"] and isinstance(meta.get("start_time"), str):
        try:
            md["recorded_at"] = _recorded_at(meta["start_time"], "start_time")
        except KinectError:
            pass
    dancers = {}
    names = meta.get("body_names")
    if isinstance(names, list):
        for slot, name in enumerate(names[:MAX_DANCERS]):
            if isinstance(name, str) and name.strip():
                dancers[slot] = {"slot": slot, "name": name.strip()[:MAX_TEXT], "role": ""}
    if not dancers and isinstance(meta.get("dancer"), str) and meta["dancer"].strip():
        dancers[0] = {"slot": 0, "name": meta["dancer"].strip()[:MAX_TEXT], "role": ""}
    if isinstance(meta.get("dancers"), list):
        try:
            for d in _dancers(meta["dancers"], "dancers"):
                dancers[d["slot"]] = d
        except KinectError:
            pass
    md["dancers"] = [dancers[s] for s in sorted(dancers)]
    origin = meta.get("recorded_from")
    if isinstance(origin, dict):
        said = {k: v.strip()[:MAX_TEXT] for k, v in origin.items() if isinstance(v, str) and v.strip()}
        if not md["source"]:
            # A dataset file is named by its dataset and file; a take by its title.
            if "dataset" in said and "source" in said:
                md["source"] = f"{said['dataset']}: {said['source']}"
            else:
                md["source"] = said.get("title") or said.get("source") or said.get("file", "")
        if not md["credits"]:
            md["credits"] = said.get("credits") or said.get("notes", "")
    return md


def apply_change(md: dict, path: str, value) -> tuple[dict, str, object, object]:
    """``md`` with the field at ``path`` set to ``value`` (a new dict; ``md`` is untouched).

    Returns ``(new_md, path, old, new)`` with ``old``/``new`` the normalised
    values at that path.  Paths: a field name; ``dance.KEY``;
    ``dancers.N.KEY`` with N the dancer's number from 1 (body slot N - 1).
    """
    new_md = copy.deepcopy(md)
    parts = path.split(".")
    if len(parts) == 1:
        old = md.get(parts[0])
        new = check_field(parts[0], value)
        new_md[parts[0]] = new
    elif len(parts) == 2 and parts[0] == "dance" and parts[1] in DANCE_KEYS:
        old = md["dance"][parts[1]]
        new = _text(value, path)
        new_md["dance"][parts[1]] = new
    elif (len(parts) == 3 and parts[0] == "dancers" and parts[1].isascii() and parts[1].isdigit()
          and 1 <= int(parts[1]) <= MAX_DANCERS and parts[2] in DANCER_KEYS):
        slot = int(parts[1]) - 1
        by_slot = {d["slot"]: d for d in new_md["dancers"]}
        entry = by_slot.setdefault(slot, {"slot": slot, "name": "", "role": ""})
        old = entry[parts[2]]
        new = _text(value, path)
        entry[parts[2]] = new
        new_md["dancers"] = _dancers(list(by_slot.values()), "dancers")
    else:
        check_field(path, value)  # raises with the list of fields
        raise KinectError(f"{path!r} is not a metadata field")
    return new_md, path, old, new


def dancer_names(md: dict, n_slots: int) -> list[str]:
    """A name per body slot ("" for unnamed), as the take's ``body_names`` are."""
    names = [""] * n_slots
    for d in md["dancers"]:
        if d["slot"] < n_slots:
            names[d["slot"]] = d["name"]
    return names


def search_text(md: dict) -> str:
    """Every word a search can match, lowercased and accent-folded."""
    parts = [md[f] for f in TEXT_FIELDS if f != "recorded_at"]
    parts += [d[k] for d in md["dancers"] for k in DANCER_KEYS]
    parts += list(md["dance"].values()) + md["tags"] + [md["recorded_at"][:10]]
    return fold(" ".join(p for p in parts if p))


def fold(text: str) -> str:
    """Lowercase without accents, so that "jose" finds "José"."""
    decomposed = unicodedata.normalize("NFKD", text.casefold())
    return "".join(c for c in decomposed if not unicodedata.combining(c))


def dublin_core(md: dict) -> dict:
    """The fields as DCMI Metadata Terms (``dcterms:``) where a term exists.

    Title, created (the recording time), contributor (each dancer, with the
    role), creator (who recorded), spatial (the place), subject (the dance,
    its tradition, the tags), coverage (the dance's region), description
    (the notes), rights, license, source, and the consent statement under
    ``dcterms:accessRights`` (it governs who may use the recording).
    """
    dc: dict = {}

    def put(term, value):
        if value:
            dc[f"dcterms:{term}"] = value

    title = md["title"]
    if title and md["take_number"]:
        title = f"{title}, take {md['take_number']}"
    put("title", title)
    put("created", md["recorded_at"])
    put("creator", md["recorded_by"])
    put("contributor", [f"{d['name']} ({d['role']})" if d["role"] else d["name"]
                        for d in md["dancers"] if d["name"]])
    put("spatial", md["place"])
    put("subject", [v for v in (md["dance"]["name"], md["dance"]["tradition"]) if v] + md["tags"])
    put("coverage", md["dance"]["region"])
    put("description", md["notes"])
    put("rights", md["rights"])
    put("license", md["licence"])
    put("accessRights", md["consent"])
    put("source", md["source"])
    if md["credits"]:
        dc["dcterms:bibliographicCitation"] = md["credits"]
    dc["dcterms:type"] = "Dataset"
    return dc
