"""GNSS forecast: visibility behind horizon masks, DOP, availability, denied segments, cached pipeline.

Entry points: `run_forecast` (cached by `load_cached`) -> `ForecastResult`; `sky_tracks` of one
sample; `visible_and_dop` (the visibility loop); the segment edits (`update_auto_segments`, ...);
`predict_storage`, the map storage the visual segments need.
"""

from geoloc_studio.forecast.pipeline import inputs_hash, load_cached, run_forecast
from geoloc_studio.forecast.result import ForecastResult, SegmentStats, sky_tracks
from geoloc_studio.forecast.segments import (
    add_segment,
    delete_segment,
    merge_segments,
    split_segment,
    update_auto_segments,
)
from geoloc_studio.forecast.summary import StoragePrediction, predict_storage, visual_length_m
from geoloc_studio.forecast.visibility import Visibility, dop, fix_mask, visible_and_dop

__all__ = [
    "ForecastResult", "SegmentStats", "StoragePrediction", "Visibility", "add_segment", "delete_segment", "dop",
    "fix_mask", "inputs_hash", "load_cached", "merge_segments", "predict_storage", "run_forecast", "sky_tracks",
    "split_segment", "update_auto_segments", "visible_and_dop", "visual_length_m",
]
