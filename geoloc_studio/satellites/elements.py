"""Element sets: CelesTrak-style TLE/3LE text and OMM (JSON, CSV, XML), tagged by constellation."""

from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

from sgp4 import omm
from sgp4.api import Satrec

from geoloc_studio.errors import InputError

CONSTELLATIONS = ("gps", "galileo", "glonass", "beidou", "qzss", "other")

_NAME_RULES = [
    ("gps", re.compile(r"\bGPS\b|NAVSTAR", re.I)),
    ("galileo", re.compile(r"GALILEO|\bGSAT\d", re.I)),
    ("glonass", re.compile(r"GLONASS|\bGLO\b", re.I)),
    ("beidou", re.compile(r"BEIDOU|COMPASS", re.I)),
    ("qzss", re.compile(r"\bQZS|MICHIBIKI", re.I)),
]
# GLONASS satellites are named "COSMOS nnnn (7xx)" / "(8xx)": the slot number tags them.
_GLONASS_COSMOS = re.compile(r"COSMOS\s+\d+\s*\((7|8)\d\d[A-Z]?\)", re.I)
_FILE_RULES = [
    ("gps", re.compile(r"gps|navstar", re.I)),
    ("galileo", re.compile(r"galileo|gal\b", re.I)),
    ("glonass", re.compile(r"glo", re.I)),
    ("beidou", re.compile(r"beidou|bds|compass", re.I)),
    ("qzss", re.compile(r"qzs", re.I)),
]


@dataclass
class Satellite:
    """One element set, ready for SGP4."""

    name: str
    norad_id: int
    constellation: str
    epoch_utc: datetime
    satrec: Satrec
    source: str  # "file:line" (TLE) or "file:record" (OMM)


def constellation_of(name: str, file_name: str = "") -> str:
    """Constellation tag from a satellite name, else from the file name, else ``"other"``."""
    for tag, rule in _NAME_RULES:
        if rule.search(name):
            return tag
    if _GLONASS_COSMOS.search(name):
        return "glonass"
    for tag, rule in _FILE_RULES:
        if rule.search(file_name):
            return tag
    return "other"


def tle_checksum(line: str) -> int:
    """Modulo-10 checksum of the first 68 columns: digits count their value, '-' counts 1."""
    return sum(int(c) if c.isdigit() else (c == "-") for c in line[:68]) % 10


def _epoch_utc(satrec: Satrec) -> datetime:
    jd = satrec.jdsatepoch + satrec.jdsatepochF
    return datetime(2000, 1, 1, 12, tzinfo=UTC) + timedelta(days=jd - 2451545.0)


def _check_tle_line(path: Path, lineno: int, line: str, number: str) -> list[str]:
    where = f"{path}:{lineno}"
    if len(line) != 69:
        return [f"{where}: TLE line {number} has {len(line)} columns, expected 69"]
    if not line[68].isdigit():
        return [f"{where}: TLE line {number} does not end with a checksum digit"]
    expected = tle_checksum(line)
    if int(line[68]) != expected:
        return [f"{where}: bad TLE checksum (line ends with {line[68]}, columns 1-68 sum to {expected})"]
    return []


def _parse_tle_text(path: Path, text: str) -> tuple[list[Satellite], list[str]]:
    lines = text.splitlines()
    sats: list[Satellite] = []
    errors: list[str] = []
    name = ""
    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        lineno = i + 1
        if not line.strip():
            i += 1
            continue
        if line.startswith("1 "):
            nxt = lines[i + 1].rstrip() if i + 1 < len(lines) else ""
            if not nxt.startswith("2 "):
                errors.append(f"{path}:{lineno}: TLE line 1 is not followed by a line 2")
                i += 1
                continue
            problems = _check_tle_line(path, lineno, line, "1") + _check_tle_line(path, lineno + 1, nxt, "2")
            if not problems and line[2:7] != nxt[2:7]:
                problems = [f"{path}:{lineno + 1}: catalogue number {nxt[2:7]!r} differs from line 1's {line[2:7]!r}"]
            if not problems:
                try:
                    satrec = Satrec.twoline2rv(line, nxt)
                except (ValueError, IndexError) as exc:
                    problems = [f"{path}:{lineno}: unreadable TLE ({exc})"]
            if problems:
                errors.extend(problems)
            else:
                label = name or f"NORAD {satrec.satnum}"
                sats.append(
                    Satellite(label, int(satrec.satnum), constellation_of(label, path.name),
                              _epoch_utc(satrec), satrec, f"{path}:{lineno}")
                )
            name = ""
            i += 2
            continue
        if line.startswith("2 ") and len(line) >= 60 and line[2:7].strip().isdigit():
            errors.append(f"{path}:{lineno}: TLE line 2 without a line 1 before it")
            i += 1
            continue
        if name:
            errors.append(f"{path}:{lineno - 1}: name line {name!r} is not followed by TLE line 1")
        # 3LE name lines may start with "0 ".
        name = line[2:].strip() if line.startswith("0 ") else line.strip()
        i += 1
    if name:
        errors.append(f"{path}:{len(lines)}: name line {name!r} at the end of the file has no TLE")
    return sats, errors


def _omm_satellites(path: Path, records: list[dict], first_record: int) -> tuple[list[Satellite], list[str]]:
    sats, errors = [], []
    for k, fields in enumerate(records):
        where = f"{path}:{'record ' if path.suffix.lower() != '.csv' else ''}{k + first_record}"
        try:
            satrec = Satrec()
            omm.initialize(satrec, fields)
        except (KeyError, ValueError, TypeError) as exc:
            errors.append(f"{where}: bad OMM record ({type(exc).__name__}: {exc})")
            continue
        name = str(fields.get("OBJECT_NAME") or f"NORAD {satrec.satnum}").strip()
        sats.append(Satellite(name, int(satrec.satnum), constellation_of(name, path.name),
                              _epoch_utc(satrec), satrec, where))
    return sats, errors


def _parse_file(path: Path) -> tuple[list[Satellite], list[str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{path}: element set file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read element set file ({exc})", path) from None
    head = text.lstrip()[:200]
    if head.startswith(("[", "{")):
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}:{exc.lineno}: invalid OMM JSON ({exc.msg})", path) from None
        records = data if isinstance(data, list) else [data]
        if not all(isinstance(r, dict) for r in records):
            raise InputError(f"{path}: OMM JSON must be an object or a list of objects", path)
        return _omm_satellites(path, records, 1)
    if head.startswith("<"):
        try:
            records = list(omm.parse_xml(io.StringIO(text)))
        except Exception as exc:  # noqa: BLE001 -- xml.etree raises ParseError, a SyntaxError subclass
            raise InputError(f"{path}: invalid OMM XML ({exc})", path) from None
        return _omm_satellites(path, records, 1)
    if "OBJECT_NAME" in head.splitlines()[0] and "," in head:
        records = list(omm.parse_csv(io.StringIO(text)))
        return _omm_satellites(path, records, 2)  # CSV record k is on line k + 2 (header first)
    return _parse_tle_text(path, text)


def load_elements(paths, strict: bool = True) -> tuple[list[Satellite], list[str]]:
    """Read element sets from TLE/3LE or OMM files; return (satellites, problems).

    Bad records are reported as ``file:line: problem``; with ``strict`` any problem raises
    :class:`InputError` listing all of them. Duplicate catalogue numbers keep the newest epoch.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    by_norad: dict[int, Satellite] = {}
    problems: list[str] = []
    for p in paths:
        path = Path(p)
        sats, errors = _parse_file(path)
        problems.extend(errors)
        if not sats and not errors:
            problems.append(f"{path}: no element sets found")
        for sat in sats:
            old = by_norad.get(sat.norad_id)
            if old is None or sat.epoch_utc > old.epoch_utc:
                by_norad[sat.norad_id] = sat
    if strict and problems:
        shown = "\n  ".join(problems[:20])
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise InputError(f"{len(problems)} problem(s) in element sets:\n  {shown}{more}",
                         Path(problems[0].split(":")[0]))
    return list(by_norad.values()), problems


def stale_warnings(satellites: list[Satellite], start_utc: datetime, end_utc: datetime,
                   max_age_days: float = 3.0) -> list[str]:
    """One warning per file whose element sets' epochs lie more than ``max_age_days`` outside the window."""
    limit = timedelta(days=max_age_days)
    by_file: dict[str, list[float]] = {}
    for sat in satellites:
        gap = max(start_utc - sat.epoch_utc, sat.epoch_utc - end_utc, timedelta(0))
        if gap > limit:
            by_file.setdefault(sat.source.rsplit(":", 1)[0], []).append(gap.total_seconds() / 86400.0)
    return [
        f"{f}: {len(gaps)} element set(s) are {min(gaps):.1f}-{max(gaps):.1f} days from the time window "
        f"{start_utc:%Y-%m-%d %H:%M}..{end_utc:%Y-%m-%d %H:%M} UTC (more than {max_age_days:g}): positions degrade"
        for f, gaps in by_file.items()
    ]
