"""What the Overview shows of a cached forecast, kept in a small JSON file beside it.

Reading ``forecast.npz`` needs numpy (0.12 s of CPU to import, about half a bare Textual app's
whole start): the glance lets the app's first full screen show the forecast's real numbers
(samples, epochs, satellites, GLONASS slots, unknown length, warnings, the proposed segments)
with the standard library alone; the arrays load right after. It is written by
:meth:`ForecastResult.save` after the cache (the old glance removed first, so that a crash in
between leaves none rather than a stale one) and read only while its inputs hash equals the
project's current one (:func:`geoloc_studio.forecast.inputs.inputs_hash`), the cache's own key.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from geoloc_studio.fsutil import atomic_write_text

GLANCE_FILE = "forecast_glance.json"
GLANCE_FORMAT_VERSION = 1


@dataclass
class SegmentStats:
    """A proposed (or kept) segment with the forecast numbers behind it."""

    id: str
    start_m: float
    end_m: float
    mode: str = "visual"
    source: str = "auto"
    note: str = ""
    availability: float = float("nan")  # worst sample availability inside the segment, 0..1
    min_usable: int = 0  # fewest usable satellites at any sample and epoch inside the segment

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m


@dataclass(frozen=True)
class GlonassSlot:
    """A GLONASS satellite of the forecast and the slot its orbit puts it in (0: none, then why)."""

    vehicle: str  # its vehicle number ("758"), else its element-set name
    slot: int  # 1-24; 0: none
    label: str  # the slot as a receiver shows it ("R12"); "" without one
    reason: str  # why it has no slot ("" when it has one)


@dataclass
class ForecastGlance:
    """The numbers of one cached forecast that the Overview shows."""

    inputs_hash: str
    n_samples: int
    n_epochs: int
    n_satellites: int
    last_chainage_m: float  # the route length the Overview shows (the last sample's chainage)
    n_unknown: int  # samples neither denied nor open (the DSM too small)
    unknown_length_m: float
    settings: dict  # the settings snapshot the forecast was computed with
    warnings: list[str] = field(default_factory=list)
    segments: list[SegmentStats] = field(default_factory=list)  # the forecast's proposals
    glonass: list[GlonassSlot] = field(default_factory=list)

    def outdated_for(self, settings) -> bool:
        """True when ``settings`` (ForecastSettings) differ from the ones the forecast was computed with."""
        return settings_differ(self.settings, settings)


def settings_differ(snapshot: dict, settings) -> bool:
    now = settings.model_dump(mode="json")
    return any(snapshot.get(k) != v for k, v in now.items())


def glance_of(result) -> ForecastGlance:
    """The glance of a :class:`~geoloc_studio.forecast.result.ForecastResult` (numpy: its arrays)."""
    from geoloc_studio.satellites.glonass import slot_label, slots_from_positions, vehicle_number

    slots = slots_from_positions(result.sat_ecef_m, result.times_utc, result.sat_name, result.sat_constellation)
    glonass = [GlonassSlot(vehicle_number(str(n)) or str(n), int(slots.slot[k]),
                           slot_label(int(slots.slot[k])) if slots.slot[k] else "", str(slots.reasons[k]))
               for k, (n, c) in enumerate(zip(result.sat_name, result.sat_constellation, strict=True))
               if str(c) == "glonass"]
    ch = result.chainage_m
    return ForecastGlance(
        inputs_hash=result.inputs_hash, n_samples=result.n_samples, n_epochs=result.n_epochs,
        n_satellites=len(result.sat_name), last_chainage_m=float(ch[-1]) if len(ch) else 0.0,
        n_unknown=int((result.unknown & ~result.denied).sum()), unknown_length_m=result.unknown_length_m,
        settings=dict(result.settings), warnings=[str(w) for w in result.warnings],
        segments=list(result.segments), glonass=glonass,
    )


def save_glance(path: str | Path, glance: ForecastGlance) -> None:
    doc = {"format_version": GLANCE_FORMAT_VERSION, **asdict(glance)}
    atomic_write_text(path, json.dumps(doc, indent=1))


def load_glance(path: str | Path, key: str) -> ForecastGlance | None:
    """The glance at ``path`` if it was made for inputs hash ``key``; None if absent, damaged,
    of another format or made from other inputs (the app then reads the cache itself)."""
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
        if doc.pop("format_version") != GLANCE_FORMAT_VERSION or doc["inputs_hash"] != key:
            return None
        doc["segments"] = [SegmentStats(**s) for s in doc["segments"]]
        doc["glonass"] = [GlonassSlot(**g) for g in doc["glonass"]]
        return ForecastGlance(**doc)
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return None  # a missing or damaged glance: the cache is read instead
