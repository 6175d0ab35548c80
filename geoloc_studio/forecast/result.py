"""The forecast result: plain numpy arrays, saved to and loaded from the project cache.

Shapes: ``n`` route samples, ``a`` azimuths, ``e`` epochs, ``s`` satellites.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from geoloc_studio.forecast.glance import GLANCE_FILE, SegmentStats, glance_of, save_glance, settings_differ
from geoloc_studio.fsutil import atomic_write_bytes

RESULT_FORMAT_VERSION = 1


@dataclass
class ForecastResult:
    """Everything the forecast computed for one project.

    Horizon angles are degrees above the local horizontal (Earth curvature included) for
    azimuths clockwise from true north. ``horizon_deg`` is nan where the DSM did not cover
    the ray at all; ``unknown`` flags samples that what the DSM shows does not deny but whose
    uncovered ray ends could hide an obstruction above the cut-off: each sample is in one of
    three states, GNSS, denied or unknown (:meth:`state`). DOP values are ``inf`` when the usable satellites cannot
    solve position + one clock per constellation.
    """

    chainage_m: np.ndarray  # (n,)
    x_m: np.ndarray  # (n,) working CRS
    y_m: np.ndarray  # (n,)
    lon_deg: np.ndarray  # (n,)
    lat_deg: np.ndarray  # (n,)
    ground_m: np.ndarray  # (n,) ground height used under the antenna
    antenna_z_m: np.ndarray  # (n,) absolute antenna height
    times_utc: np.ndarray  # (e,) datetime64[s], UTC
    azimuths_deg: np.ndarray  # (a,) true azimuths of the rays
    horizon_deg: np.ndarray  # (n, a)
    covered_m: np.ndarray  # (n, a) distance along each ray inside the DSM
    unknown: np.ndarray  # (n,) bool
    sky_view_factor: np.ndarray  # (n,) 0..1
    sat_name: np.ndarray  # (s,) str
    sat_norad: np.ndarray  # (s,) int
    sat_constellation: np.ndarray  # (s,) str: gps, galileo, glonass, beidou, qzss, other
    sat_ecef_m: np.ndarray  # (e, s, 3) ITRS positions, for sky_tracks
    usable: np.ndarray  # (n, e) int16, selected constellations
    usable_by_constellation: dict[str, np.ndarray]  # name -> (n, e) int16
    blocked: np.ndarray  # (n, e) int16: above the cut-off but below the horizon mask
    pdop: np.ndarray  # (n, e) float32
    hdop: np.ndarray  # (n, e) float32
    vdop: np.ndarray  # (n, e) float32
    availability: np.ndarray  # (n,) share of epochs with a fix
    min_usable: np.ndarray  # (n,) int16
    mean_usable: np.ndarray  # (n,) float32
    segments: list[SegmentStats]
    route_length_m: float
    denied_length_m: float
    settings: dict  # snapshot of the forecast settings (JSON-able)
    crs: str = ""
    warnings: list[str] = field(default_factory=list)
    inputs_hash: str = ""

    @property
    def n_samples(self) -> int:
        return int(self.chainage_m.shape[0])

    @property
    def n_epochs(self) -> int:
        return int(self.times_utc.shape[0])

    @property
    def denied(self) -> np.ndarray:
        """(n,) bool: availability below the threshold on what the DSM shows."""
        return self.availability < float(self.settings.get("availability_threshold", 0.95))

    def state(self) -> np.ndarray:
        """(n,) str: ``"gnss"``, ``"denied"`` or ``"unknown"`` per sample."""
        out = np.full(self.n_samples, "gnss", dtype="<U7")
        out[self.denied] = "denied"
        out[self.unknown & ~self.denied] = "unknown"
        return out

    @property
    def sample_length_m(self) -> np.ndarray:
        """(n,) route length each sample stands for (half the way to each neighbour)."""
        return sample_lengths_m(self.chainage_m, self.route_length_m)

    @property
    def unknown_length_m(self) -> float:
        return float(self.sample_length_m[self.unknown & ~self.denied].sum())

    def sample_at(self, chainage_m: float) -> int:
        """Index of the sample nearest to ``chainage_m``."""
        return int(np.argmin(np.abs(self.chainage_m - chainage_m)))

    def worst_availability(self, start_m: float, end_m: float) -> float:
        """The lowest sample availability in [start_m, end_m] (the nearest sample's if none is inside)."""
        from geoloc_studio.forecast.segments import samples_inside

        return float(np.min(self.availability[samples_inside(self.chainage_m, start_m, end_m)]))

    def outdated_for(self, settings) -> bool:
        """True when ``settings`` (ForecastSettings) differ from the ones this result was computed with."""
        return settings_differ(self.settings, settings)

    def sky_tracks(self, sample_index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Azimuth, elevation (degrees, (s, e)) and usable mask of every satellite at one sample."""
        return sky_tracks(self, sample_index)

    def horizon_at(self, sample_index: int, azimuth_deg: np.ndarray) -> np.ndarray:
        """Horizon mask of one sample interpolated (periodically) at ``azimuth_deg``; nan -> 0."""
        h = np.nan_to_num(self.horizon_deg[sample_index], nan=0.0)
        return np.interp(np.mod(azimuth_deg, 360.0), self.azimuths_deg, h, period=360.0)

    # -- cache ---------------------------------------------------------------------------

    def save(self, path: str | Path) -> None:
        """Write the result as one ``.npz`` (atomically), and its glance beside it (``forecast/glance.py``)."""
        import io

        glance = Path(path).with_name(GLANCE_FILE)
        glance.unlink(missing_ok=True)  # never beside a cache it does not describe, even after a crash

        arrays: dict[str, np.ndarray] = {}
        meta: dict = {"format_version": RESULT_FORMAT_VERSION}
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                arrays[f.name] = value.astype("U") if value.dtype == object else value
            elif f.name == "usable_by_constellation":
                meta["constellations"] = list(value)
                for name, arr in value.items():
                    arrays[f"usable__{name}"] = arr
            elif f.name == "segments":
                meta["segments"] = [s.__dict__ for s in value]
            else:
                meta[f.name] = value
        arrays["times_utc"] = self.times_utc.astype("datetime64[s]").astype(np.int64)
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        atomic_write_bytes(path, buf.getvalue())
        save_glance(glance, glance_of(self))

    @classmethod
    def load(cls, path: str | Path) -> ForecastResult | None:
        """Read a result written by :meth:`save`; None if absent or of another format version."""
        path = Path(path)
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(bytes(z["__meta__"]).decode())
                if meta.get("format_version") != RESULT_FORMAT_VERSION:
                    return None
                kwargs = {}
                for f in fields(cls):
                    if f.name == "usable_by_constellation":
                        kwargs[f.name] = {c: z[f"usable__{c}"] for c in meta["constellations"]}
                    elif f.name == "segments":
                        kwargs[f.name] = [SegmentStats(**s) for s in meta["segments"]]
                    elif f.name in z.files:
                        kwargs[f.name] = z[f.name]
                    elif f.name in meta:
                        kwargs[f.name] = meta[f.name]
        except (OSError, ValueError, KeyError, json.JSONDecodeError):
            return None  # a damaged cache is simply recomputed
        kwargs["times_utc"] = kwargs["times_utc"].astype("datetime64[s]")
        return cls(**kwargs)


def sample_lengths_m(chainage_m: np.ndarray, route_length_m: float) -> np.ndarray:
    """Length of route each sample stands for: from half-way to its previous neighbour to half-way
    to its next (the ends to the route's ends); they add up to the route length."""
    ch = np.asarray(chainage_m, dtype=np.float64)
    if ch.size == 0:
        return ch
    edges = np.concatenate([[0.0], (ch[1:] + ch[:-1]) / 2, [max(float(route_length_m), float(ch[-1]))]])
    return np.diff(edges)


def sky_tracks(result: ForecastResult, sample_index: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Azimuth and elevation in degrees, each (s, e), and the usable mask (s, e) at one sample.

    Usable means above the cut-off and above the horizon mask at that azimuth, and of a
    selected constellation. Costs a few milliseconds: one (e, s, 3) rotation. (For a project,
    pass ``load_cached(project)``.)
    """
    from geoloc_studio.satellites.azel import azel_from_enu, enu_rotation, geodetic_to_ecef_m

    i = int(sample_index)
    observer = geodetic_to_ecef_m(result.lon_deg[i], result.lat_deg[i], result.antenna_z_m[i])
    enu = (result.sat_ecef_m - observer) @ enu_rotation(result.lon_deg[i], result.lat_deg[i]).T  # (e, s, 3)
    az_deg, el_deg = azel_from_enu(np.moveaxis(enu, -1, 0).transpose(0, 2, 1))  # each (s, e)
    cutoff = float(result.settings.get("elevation_cutoff_deg", 0.0))
    selected = np.isin(result.sat_constellation, list(result.settings.get("constellations", [])))
    usable = (el_deg > cutoff) & (el_deg > result.horizon_at(i, az_deg)) & selected[:, None]
    return az_deg, el_deg, usable
