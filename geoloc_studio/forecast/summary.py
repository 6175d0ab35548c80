"""What the forecast means for the map: the one definition of the visual length and the storage it
needs, shown by `geoloc-studio forecast`, `geoloc-studio demo --summary` and the app's Overview."""

from __future__ import annotations

from dataclasses import dataclass

from geoloc_studio.forecast.segments import (
    COMPACT_PACK_BYTES_PER_M,
    PAPER_BYTES_PER_M,
    measured_pack_bytes_per_m,
    predicted_storage_bytes,
)

MEASURED = "measured on this project's packs"
BUDGET = "the map-pack size budget"


@dataclass(frozen=True)
class StoragePrediction:
    """Storage of the visual maps for ``visual_length_m`` of route."""

    visual_length_m: float
    paper_bytes: float  # at paper 1's ~30 MB per 100 m
    pack_bytes: float  # as geoloc-studio map packs
    pack_bytes_per_m: float
    pack_rate_source: str  # MEASURED once a pack of this project is built, else BUDGET

    def text(self) -> str:
        """One line for the shells: both figures, and where the map-pack rate comes from."""
        packs = "as a compact map pack" if self.pack_rate_source == BUDGET else f"as map packs ({MEASURED})"
        return (f"{self.paper_bytes / 1e6:,.1f} MB at {PAPER_BYTES_PER_M * 100 / 1e6:.0f} MB/100 m (paper); "
                f"{self.pack_bytes / 1e6:,.1f} MB {packs}")


def visual_length_m(segments) -> float:
    """Total length of the segments in visual mode (where a map is needed)."""
    return float(sum(s.end_m - s.start_m for s in segments if s.mode == "visual"))


def predict_storage(visual_m: float, map_builds=()) -> StoragePrediction:
    """Storage for ``visual_m`` of visual segments; the map-pack rate is the mean of the project's
    finished packs (``map_builds``) when there are any, else the size budget."""
    measured = measured_pack_bytes_per_m(map_builds)
    rate = measured if measured is not None else COMPACT_PACK_BYTES_PER_M
    return StoragePrediction(float(visual_m), predicted_storage_bytes(visual_m), predicted_storage_bytes(visual_m, rate),
                             rate, MEASURED if measured is not None else BUDGET)
