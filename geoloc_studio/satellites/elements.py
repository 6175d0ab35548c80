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

from geoloc_studio.errors import InputError, printable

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
    if not any(line.startswith(("1 ", "2 ")) for line in lines):
        # Say what the file is not, without echoing a line of it (it may be anyone's file).
        return [], [f"{path}: not an element-set file (no TLE line starting with '1 ', and not OMM JSON, CSV or XML)"]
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
                label = printable(name)[:64] or f"NORAD {satrec.satnum}"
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
            errors.append(f"{path}:{lineno - 1}: name line {printable(name)[:40]!r} is not followed by TLE line 1")
        # 3LE name lines may start with "0 ".
        name = line[2:].strip() if line.startswith("0 ") else line.strip()
        i += 1
    if name:
        errors.append(f"{path}:{len(lines)}: name line {printable(name)[:40]!r} at the end of the file has no TLE")
    return sats, errors


def _omm_satellites(path: Path, records: list[dict], first_record: int) -> tuple[list[Satellite], list[str]]:
    sats, errors = [], []
    for k, fields in enumerate(records):
        where = f"{path}:{'record ' if path.suffix.lower() != '.csv' else ''}{k + first_record}"
        try:
            satrec = Satrec()
            omm.initialize(satrec, fields)
            satnum = int(satrec.satnum)
        except (KeyError, ValueError, TypeError, AttributeError, OverflowError, IndexError) as exc:
            errors.append(f"{where}: bad OMM record ({type(exc).__name__}: {printable(exc)[:120]})")
            continue
        name = printable(fields.get("OBJECT_NAME") or f"NORAD {satnum}").strip()[:64]
        try:
            epoch = _epoch_utc(satrec)
        except (OverflowError, ValueError) as exc:
            errors.append(f"{where}: bad OMM record (EPOCH: {exc})")
            continue
        sats.append(Satellite(name, satnum, constellation_of(name, path.name), epoch, satrec, where))
    return sats, errors


def _parse_file(path: Path) -> tuple[list[Satellite], list[str]]:
    from geoloc_studio.plugins import ELEMENT_SOURCES, load

    plugin = load(ELEMENT_SOURCES, path.suffix) if path.suffix else None
    if plugin is not None:  # a format of its own, turned into 3LE text that is checked like any other
        return _parse_tle_text(path, plugin(path))
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise InputError(f"{path}: {path.stat().st_size / 1e6:.0f} MB is too large for an element-set file "
                             f"(at most {MAX_FILE_BYTES / 1e6:.0f} MB)", path)
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{path}: element set file not found", path) from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not an element-set file (not UTF-8 text)", path) from None
    except (OSError, RuntimeError) as exc:
        raise InputError(f"{path}: cannot read element set file ({getattr(exc, 'strerror', None) or exc})", path) from None
    head = text.lstrip()[:200]
    if not head:
        return [], [f"{path}: the element-set file is empty"]
    if "\0" in text:
        return [], [f"{path}: not an element-set file (binary content)"]
    if head.startswith(("[", "{")):
        try:
            data = json.loads(text)
        except (json.JSONDecodeError, RecursionError) as exc:
            where = f"{path}:{exc.lineno}" if isinstance(exc, json.JSONDecodeError) else str(path)
            raise InputError(f"{where}: invalid OMM JSON ({getattr(exc, 'msg', 'nested too deeply')})", path) from None
        records = data if isinstance(data, list) else [data]
        if not all(isinstance(r, dict) for r in records):
            raise InputError(f"{path}: OMM JSON must be an object or a list of objects", path)
        return _omm_satellites(path, records, 1)
    if head.startswith("<"):
        try:
            records = list(omm.parse_xml(io.StringIO(text)))
        except Exception as exc:  # noqa: BLE001 -- xml.etree raises ParseError, a SyntaxError subclass
            raise InputError(f"{path}: invalid OMM XML ({printable(exc)[:120]})", path) from None
        return _omm_satellites(path, records, 1)
    if "OBJECT_NAME" in head.splitlines()[0] and "," in head:
        try:
            records = list(omm.parse_csv(io.StringIO(text)))
        except Exception as exc:  # noqa: BLE001 -- sgp4's CSV reader raises csv.Error, KeyError, ValueError...
            raise InputError(f"{path}: invalid OMM CSV ({printable(exc)[:120]})", path) from None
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
        sats, implausible = _plausible(sats)
        problems.extend(errors + implausible)
        if not sats and not errors and not implausible:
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


#: An element-set file larger than this is not one (the whole active catalogue is ~3 MB as TLE).
MAX_FILE_BYTES = 64_000_000
EARTH_RADIUS_KM = 6378.137
MU_KM3_S2 = 398600.4418
#: Mean altitude a - R of each constellation's orbits (km), with room for every plane in use:
#: GPS 20 180, Galileo 23 222 (the two eccentric GSAT0201/0202 ~21 600), GLONASS 19 100, BeiDou MEO
#: 21 528 and IGSO/GEO 35 786, QZSS IGSO/GEO 35 786.
ALTITUDE_KM = {
    "gps": [(19000.0, 21500.0)],
    "galileo": [(21000.0, 24500.0)],
    "glonass": [(18500.0, 20000.0)],
    "beidou": [(20500.0, 22500.0), (34500.0, 37000.0)],
    "qzss": [(34500.0, 37000.0)],
}
#: The most eccentric navigation orbits flown (Galileo's GSAT0201/0202: 0.16; QZSS: 0.08).
MAX_GNSS_ECCENTRICITY = 0.25


def _plausible(sats: list[Satellite]) -> tuple[list[Satellite], list[str]]:
    """Satellites whose orbit can be a navigation satellite's, and one problem per other one."""
    import math

    kept, problems = [], []
    for sat in sats:
        rec = sat.satrec
        e, n_rad_min = float(rec.ecco), float(rec.no_kozai)
        if not (math.isfinite(e) and math.isfinite(n_rad_min)) or n_rad_min <= 0:
            problems.append(f"{sat.source}: {sat.name}: mean motion {n_rad_min!r} rad/min / eccentricity {e!r} "
                            "are not an orbit")
            continue
        rev_day = n_rad_min * 1440.0 / (2 * math.pi)
        a_km = (MU_KM3_S2 / (n_rad_min / 60.0) ** 2) ** (1 / 3)
        alt_km = a_km - EARTH_RADIUS_KM
        perigee_km = a_km * (1 - e) - EARTH_RADIUS_KM
        where = f"{sat.source}: {sat.name} (NORAD {sat.norad_id})"
        if not 0 <= e < 1:
            problems.append(f"{where}: eccentricity {e:.7g} is not a closed orbit (must be in [0, 1))")
        elif perigee_km < 100.0:
            problems.append(f"{where}: eccentricity {e:.7g} and mean motion {rev_day:.4f} rev/day put the perigee at "
                            f"{perigee_km:,.0f} km, inside the Earth or its atmosphere: a damaged element set")
        elif sat.constellation in ALTITUDE_KM and e > MAX_GNSS_ECCENTRICITY:
            problems.append(f"{where}: eccentricity {e:.7g} is impossible for a {sat.constellation} satellite "
                            f"(navigation orbits are near-circular, e <= {MAX_GNSS_ECCENTRICITY:g})")
        elif sat.constellation in ALTITUDE_KM and not any(lo <= alt_km <= hi for lo, hi in ALTITUDE_KM[sat.constellation]):
            ranges = " or ".join(f"{lo:,.0f}-{hi:,.0f}" for lo, hi in ALTITUDE_KM[sat.constellation])
            problems.append(f"{where}: mean motion {rev_day:.4f} rev/day means a mean altitude of {alt_km:,.0f} km; "
                            f"{sat.constellation} satellites fly at {ranges} km")
        else:
            kept.append(sat)
    return kept, problems


#: Element sets further than this from the time window are refused, not just warned about:
#: SGP4 errors grow to tens of km within weeks, so satellites would sit in the wrong part of the sky.
MAX_EPOCH_GAP_DAYS = 14.0


def epoch_problems(satellites: list[Satellite], start_utc: datetime, end_utc: datetime,
                   max_gap_days: float = MAX_EPOCH_GAP_DAYS) -> list[str]:
    """One problem per file whose element sets lie more than ``max_gap_days`` outside the window."""
    return stale_warnings(satellites, start_utc, end_utc, max_gap_days, problem=True)


def stale_warnings(satellites: list[Satellite], start_utc: datetime, end_utc: datetime,
                   max_age_days: float = 3.0, problem: bool = False) -> list[str]:
    """One warning per file whose element sets' epochs lie more than ``max_age_days`` outside the window
    (those beyond :data:`MAX_EPOCH_GAP_DAYS` are left to :func:`epoch_problems`)."""
    limit = timedelta(days=max_age_days)
    ceiling = timedelta.max if problem else timedelta(days=MAX_EPOCH_GAP_DAYS)
    by_file: dict[str, list[float]] = {}
    for sat in satellites:
        gap = max(start_utc - sat.epoch_utc, sat.epoch_utc - end_utc, timedelta(0))
        if limit < gap <= ceiling:
            by_file.setdefault(sat.source.rsplit(":", 1)[0], []).append(gap.total_seconds() / 86400.0)
    tail = ("an element set is good for days around its epoch; use sets from within "
            f"{max_age_days:g} days of the window" if problem else "positions degrade")
    return [
        f"{f}: {len(gaps)} element set(s) are {min(gaps):.1f}-{max(gaps):.1f} days from the time window "
        f"{start_utc:%Y-%m-%d %H:%M}..{end_utc:%Y-%m-%d %H:%M} UTC (more than {max_age_days:g}): {tail}"
        for f, gaps in by_file.items()
    ]
