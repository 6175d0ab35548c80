"""GLONASS orbital slots (R01-R24, what a receiver shows) from each satellite's own orbit.

Element-set names carry only the vehicle ("COSMOS 2433 (720)"), and the vehicle in a slot changes
with every replacement. The slots are places in the nominal constellation, which the GLONASS ICD
(edition 5.1, 2008) fixes absolutely: at 00:00 Moscow time (UTC+3) on 1 January 1983, plane i
(1-3) has its ascending node at 251 deg 15' 00" + 120 deg (i - 1) and slot j (1-24, plane
1 + (j - 1) // 8) is at argument of latitude 145 deg 26' 37" + 15 deg (27 - 3j + 25 j*),
j* = (j - 1) // 8. The slots advance one revolution per nominal draconic period (11 h 15 min 44 s)
and the planes regress with the nodal drift of the nominal orbit (J2, 64.8 deg).

Ground control keeps each satellite within a few degrees of its slot in argument of latitude
(period corrections), not in node (no plane changes), so after 39 years the real planes lag the
nominal ones by ~10 deg while the in-plane phase still matches to a few degrees: tested against
published slot tables for 2014, 2015 and 2022 (docs/forecast.md). A satellite is given a slot
only when it sits within ``SLOT_TOLERANCE_DEG`` of it along the orbit, within
``PLANE_TOLERANCE_DEG`` of its plane's node, and is clearly nearer to it than any other
satellite there (on-orbit spares are often parked in an occupied slot). The others keep their
vehicle number, with the reason.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta

import numpy as np

#: The ICD's reference time: 00:00 Moscow time (UTC+3), 1 January 1983.
ICD_EPOCH_UTC = datetime(1982, 12, 31, 21, 0, tzinfo=UTC)
PLANE1_NODE_DEG = 251.0 + 15.0 / 60.0
SLOT1_LATITUDE_DEG = 145.0 + 26.0 / 60.0 + 37.0 / 3600.0
DRACONIC_PERIOD_S = 11 * 3600 + 15 * 60 + 44.0
NOMINAL_INCLINATION_DEG = 64.8
_MU_M3_S2 = 3.986004418e14
_J2 = 1.08262668e-3
_EARTH_RADIUS_M = 6378137.0
#: Semi-major axis whose Keplerian period is the draconic one (25 508 km; the ICD's 19 100 km
#: altitude gives 25 478 km: 0.4 % in the nodal rate, 2 deg over 39 years).
NOMINAL_SEMI_MAJOR_AXIS_M = (_MU_M3_S2 * (DRACONIC_PERIOD_S / (2 * np.pi)) ** 2) ** (1.0 / 3.0)
#: Secular J2 regression of the nominal orbit's node (about -0.0332 deg/day).
NODE_RATE_DEG_S = float(np.degrees(
    -1.5 * (2 * np.pi / DRACONIC_PERIOD_S) * _J2 * (_EARTH_RADIUS_M / NOMINAL_SEMI_MAJOR_AXIS_M) ** 2
    * np.cos(np.radians(NOMINAL_INCLINATION_DEG))))

#: Along the orbit: the slots are 45 deg apart, kept to a few degrees; 10 deg leaves a satellite
#: being moved or parked between slots unlabelled.
SLOT_TOLERANCE_DEG = 10.0
#: Across: satellites in use sit within 2 deg of their plane's median node (2014-2022); an old
#: spare of another inclination drifts away from it (COSMOS 2413 (712): 5-6 deg).
PLANE_TOLERANCE_DEG = 3.0
#: A plane is the nominal one nearest in node, if within this (they are 120 deg apart).
PLANE_MATCH_DEG = 30.0
#: Two satellites in one slot: the nearer takes it only when the other is at least this many
#: times, and 1 deg, further (both in combined along/across degrees); else neither does.
CROWD_RATIO = 2.0
CROWD_MARGIN_DEG = 1.0

_VEHICLE_RE = re.compile(r"\((\d{3}[A-Z]?)\)\s*$")


def vehicle_number(name: str) -> str | None:
    """The GLONASS vehicle number of a CelesTrak name ("COSMOS 2501 (702K)" -> "702K"), else None."""
    m = _VEHICLE_RE.search(str(name).strip())
    return m.group(1) if m else None


def slot_label(slot: int) -> str:
    """"R07" for slot 7 (the label receivers and RINEX use)."""
    return f"R{int(slot):02d}"


def _wrap_deg(x):
    return (np.asarray(x, dtype=np.float64) + 180.0) % 360.0 - 180.0


def nominal_slots_deg(epoch_utc: datetime) -> tuple[np.ndarray, np.ndarray]:
    """Ascending node and argument of latitude of the 24 nominal slots at ``epoch_utc``, (24,) each, degrees."""
    dt_s = (epoch_utc - ICD_EPOCH_UTC).total_seconds()
    j = np.arange(1, 25)
    plane = (j - 1) // 8
    node = (PLANE1_NODE_DEG + 120.0 * plane + NODE_RATE_DEG_S * dt_s) % 360.0
    lat = (SLOT1_LATITUDE_DEG + 15.0 * (27 - 3 * j + 25 * plane) + 360.0 * dt_s / DRACONIC_PERIOD_S) % 360.0
    return node, lat


def node_and_latitude_deg(r1_m: np.ndarray, r2_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ascending node and argument of latitude at ``r1`` of the orbits through inertial positions
    ``r1`` then ``r2`` (each (s, 3), same frame, z to the pole), degrees; nan where undefined."""
    r1 = np.asarray(r1_m, dtype=np.float64)
    h = np.cross(r1, np.asarray(r2_m, dtype=np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        n_hat = h / np.linalg.norm(h, axis=-1, keepdims=True)
        node = np.arctan2(h[..., 0], -h[..., 1])
        node_hat = np.stack([np.cos(node), np.sin(node), np.zeros_like(node)], axis=-1)
        lat = np.arctan2(np.einsum("...i,...i", np.cross(node_hat, r1), n_hat), np.einsum("...i,...i", r1, node_hat))
    return np.degrees(node) % 360.0, np.degrees(lat) % 360.0


@dataclass(frozen=True)
class GlonassSlots:
    """Per satellite: its slot (1-24; 0 = none), plane (1-3; 0 = none), how far it is from the slot
    along the orbit and from its plane's node (deg), and why it has no slot ('' when it has one)."""

    slot: np.ndarray  # (s,) int
    plane: np.ndarray  # (s,) int
    along_track_deg: np.ndarray  # (s,) argument of latitude minus the nearest slot's
    off_plane_deg: np.ndarray  # (s,) node minus the median node of its plane
    reasons: list[str]
    epoch_utc: datetime

    def label(self, k: int, fallback: str) -> str:
        """"R07" when satellite ``k`` has a slot, else ``fallback`` (its vehicle label)."""
        return slot_label(self.slot[k]) if self.slot[k] else fallback


def fit_slots(node_deg, latitude_deg, epoch_utc: datetime, vehicles: list[str] | None = None) -> GlonassSlots:
    """Slots of satellites with ascending node ``node_deg`` and argument of latitude ``latitude_deg``
    (inertial, of date, at ``epoch_utc``); ``vehicles`` names them in the reasons."""
    node = np.asarray(node_deg, dtype=np.float64)
    lat = np.asarray(latitude_deg, dtype=np.float64)
    n = node.size
    names = list(vehicles) if vehicles is not None else [f"#{k + 1}" for k in range(n)]
    slot_node, slot_lat = nominal_slots_deg(epoch_utc)
    known = np.isfinite(node) & np.isfinite(lat)
    to_plane1 = _wrap_deg(np.where(known, node, 0.0) - slot_node[0])
    plane0 = np.mod(np.round(to_plane1 / 120.0), 3).astype(np.int64)  # 0..2
    node_off_nominal = _wrap_deg(to_plane1 - 120.0 * plane0)
    in_plane = known & (np.abs(node_off_nominal) <= PLANE_MATCH_DEG)
    off_plane = np.full(n, np.nan)
    for p in range(3):
        members = in_plane & (plane0 == p)
        if members.any():
            # The middle of the sorted nodes (np.median would import numpy.ma: 60 ms at app start).
            v = np.sort(node_off_nominal[members])
            median = 0.5 * (v[(v.size - 1) // 2] + v[v.size // 2])
            off_plane[members] = node_off_nominal[members] - median
    # Nearest slot of the plane along the orbit (the plane's slots are 45 deg apart).
    first = 8 * plane0
    behind = _wrap_deg(slot_lat[np.clip(first, 0, 23)] - lat)  # slot m is 45 (m - 1) deg behind the first
    m = np.mod(np.round(np.nan_to_num(behind) / 45.0), 8).astype(np.int64)
    candidate = np.where(in_plane, first + m + 1, 0)
    along = np.where(in_plane, _wrap_deg(lat - slot_lat[np.clip(candidate - 1, 0, 23)]), np.nan)
    fits = in_plane & (np.abs(along) <= SLOT_TOLERANCE_DEG) & (np.abs(off_plane) <= PLANE_TOLERANCE_DEG)
    dist = np.hypot(along, off_plane)
    slot = np.zeros(n, dtype=np.int64)
    reasons = [""] * n
    for k in range(n):
        if not known[k]:
            reasons[k] = "no position at the slot epoch"
        elif not in_plane[k]:
            gap = np.abs(_wrap_deg(node[k] - slot_node[::8])).min()
            reasons[k] = f"not in a GLONASS plane: node {gap:.0f}° from the nearest nominal plane"
        elif abs(off_plane[k]) > PLANE_TOLERANCE_DEG:
            reasons[k] = (f"off its plane: node {off_plane[k]:+.1f}° from plane {plane0[k] + 1}'s "
                          f"(over {PLANE_TOLERANCE_DEG:g}°): a spare drifting or a test orbit")
        elif abs(along[k]) > SLOT_TOLERANCE_DEG:
            reasons[k] = (f"between slots: {along[k]:+.1f}° from {slot_label(candidate[k])} along the orbit "
                          f"(over {SLOT_TOLERANCE_DEG:g}°): a spare or a satellite being moved")
    for s in sorted(set(candidate[fits].tolist())):  # (np.unique imports numpy.ma too)
        here = np.flatnonzero(fits & (candidate == s))
        here = here[np.argsort(dist[here])]
        best = here[0]
        if here.size == 1:
            slot[best] = s
            continue
        runner = dist[here[1]]
        clear = runner >= CROWD_RATIO * dist[best] and runner - dist[best] >= CROWD_MARGIN_DEG
        if clear:
            slot[best] = s
        for k in here if not clear else here[1:]:
            others = ", ".join(f"{names[o]} {dist[o]:.1f}°" for o in here if o != k)
            reasons[k] = (f"shares {slot_label(s)} with {others} (this one {dist[k]:.1f}°): "
                          + (f"{names[best]} is clearly nearer" if clear else "too close to tell which is in use"))
    return GlonassSlots(slot, np.where(in_plane, plane0 + 1, 0), along, off_plane, reasons, epoch_utc)


def _is_glonass(constellations, n: int) -> np.ndarray:
    return np.asarray(constellations if constellations is not None else ["glonass"] * n).astype(str) == "glonass"


def _aligned(fit: GlonassSlots | None, glo: np.ndarray, epoch_utc: datetime) -> GlonassSlots:
    """``fit`` (over the GLONASS satellites) spread over all satellites; the others get no slot."""
    n = glo.size
    slot, plane = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    along, off = np.full(n, np.nan), np.full(n, np.nan)
    reasons = ["not GLONASS"] * n
    if fit is not None:
        idx = np.flatnonzero(glo)
        slot[idx], plane[idx], along[idx], off[idx] = fit.slot, fit.plane, fit.along_track_deg, fit.off_plane_deg
        for k, r in zip(idx, fit.reasons):
            reasons[k] = r
    return GlonassSlots(slot, plane, along, off, reasons, epoch_utc)


def glonass_slots(satellites, epoch_utc: datetime | None = None) -> GlonassSlots:
    """Slots of element sets (``Satellite``), aligned with them (non-GLONASS: no slot); SGP4 in TEME
    at ``epoch_utc`` (default: the median epoch of the GLONASS sets, where they are best)."""
    from sgp4.api import SatrecArray

    glo = _is_glonass([s.constellation for s in satellites], len(satellites))
    sats = [s for s, g in zip(satellites, glo) if g]
    if epoch_utc is None:
        epochs = sorted(s.epoch_utc for s in sats)
        epoch_utc = epochs[len(epochs) // 2] if epochs else datetime(2000, 1, 1, tzinfo=UTC)
    if not sats:
        return _aligned(None, glo, epoch_utc)
    # A quarter of an orbit apart: the two positions span the plane well.
    times = [epoch_utc, epoch_utc + timedelta(seconds=DRACONIC_PERIOD_S / 4)]
    jd = np.array([2440587.5 + t.timestamp() / 86400.0 for t in times])
    err, r_km, _ = SatrecArray([s.satrec for s in sats]).sgp4(np.floor(jd), jd - np.floor(jd))
    r_km = np.where(err[..., None] == 0, r_km, np.nan)
    node, lat = node_and_latitude_deg(r_km[:, 0], r_km[:, 1])
    names = [vehicle_number(s.name) or s.name for s in sats]
    return _aligned(fit_slots(node, lat, epoch_utc, names), glo, epoch_utc)


def gmst_rad(times_utc: np.ndarray) -> np.ndarray:
    """Greenwich mean sidereal time (IAU 1982, the angle between TEME and the Earth-fixed frame)
    at UTC ``datetime64`` times, taking UT1 = UTC (under 0.9 s: 0.004 deg)."""
    t = np.asarray(times_utc, dtype="datetime64[us]")
    jd = (t - np.datetime64("2000-01-01T12:00:00", "us")).astype(np.float64) / 86400e6  # days from J2000
    c = jd / 36525.0
    seconds = 67310.54841 + (876600.0 * 3600.0 + 8640184.812866) * c + 0.093104 * c**2 - 6.2e-6 * c**3
    return np.radians(np.mod(seconds, 86400.0) / 240.0)


def slots_from_positions(itrs_m: np.ndarray, times_utc: np.ndarray, names, constellations) -> GlonassSlots:
    """Slots from Earth-fixed positions ``itrs_m`` (e, s, 3) at ``times_utc`` (e,) datetime64 UTC,
    as a forecast stores them: two epochs nearest a quarter orbit apart, turned back into TEME
    (the frame the element sets were propagated in) by the sidereal angle alone; polar motion
    (under 0.5") is left out. Numpy only: the app calls it when a cached forecast opens."""
    names = [str(x) for x in names]
    glo = _is_glonass(constellations, len(names))
    times = np.asarray(times_utc, dtype="datetime64[s]")
    epoch = datetime.fromisoformat(str(times[0])).replace(tzinfo=UTC) if times.size else datetime(2000, 1, 1, tzinfo=UTC)
    if not glo.any() or times.size < 2:
        fit = None if not glo.any() else fit_slots(np.full(glo.sum(), np.nan), np.full(glo.sum(), np.nan), epoch)
        return _aligned(fit, glo, epoch)
    dt_s = (times - times[0]).astype(np.float64)
    k = int(np.argmax(np.abs(np.sin(2 * np.pi * dt_s / DRACONIC_PERIOD_S))))
    theta = gmst_rad(times[[0, k]])
    cos, sin = np.cos(theta)[:, None], np.sin(theta)[:, None]
    r = np.asarray(itrs_m, dtype=np.float64)[[0, k]][:, glo]  # (2, g, 3)
    r_teme = np.stack([cos * r[..., 0] - sin * r[..., 1], sin * r[..., 0] + cos * r[..., 1], r[..., 2]], axis=-1)
    node, lat = node_and_latitude_deg(r_teme[0], r_teme[1])
    vehicles = [vehicle_number(x) or x for x, g in zip(names, glo) if g]
    return _aligned(fit_slots(node, lat, epoch, vehicles), glo, epoch)
