"""Read a route from an NMEA 0183 log: the positions of its GGA and RMC sentences, in order."""

from __future__ import annotations

from functools import reduce
from pathlib import Path

import numpy as np
from pyproj import CRS


class NmeaError(ValueError):
    pass


def _checksum_ok(sentence: str) -> bool:
    body, _, given = sentence[1:].partition("*")
    if not given:
        return True  # checksums are optional in NMEA 0183
    return reduce(lambda a, c: a ^ ord(c), body, 0) == int(given[:2], 16)


def _degrees(value: str, hemisphere: str, width: int) -> float:
    deg = float(value[:width]) + float(value[width:]) / 60.0
    return -deg if hemisphere in ("S", "W") else deg


def read_nmea(path: Path, layer: str | None = None) -> tuple[list[np.ndarray], CRS]:
    """(parts, crs) for geoloc-studio: one part of (lon, lat) vertices in WGS84."""
    from geoloc_studio.errors import InputError

    points = []
    for lineno, raw in enumerate(Path(path).read_text(errors="replace").splitlines(), start=1):
        line = raw.strip()
        if not line.startswith("$") or len(line) < 7:
            continue
        if not _checksum_ok(line):
            raise InputError(f"{path}:{lineno}: NMEA checksum mismatch in {line[:20]}...", path)
        fields = line.split("*")[0].split(",")
        kind = fields[0][3:]
        try:
            if kind == "GGA" and len(fields) > 6 and fields[6] not in ("", "0") and fields[2]:
                points.append((_degrees(fields[4], fields[5], 3), _degrees(fields[2], fields[3], 2)))
            elif kind == "RMC" and len(fields) > 6 and fields[2] == "A" and fields[3]:
                points.append((_degrees(fields[5], fields[6], 3), _degrees(fields[3], fields[4], 2)))
        except ValueError:
            raise InputError(f"{path}:{lineno}: cannot read a position from {line[:40]}", path) from None
    if len(points) < 2:
        raise InputError(f"{path}: fewer than two NMEA positions with a fix", path)
    return [np.array(points)], CRS.from_epsg(4326)
