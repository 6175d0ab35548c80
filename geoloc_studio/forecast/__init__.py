"""GNSS forecast: visibility behind horizon masks, DOP, availability, denied segments, cached pipeline."""

from geoloc_studio.forecast.pipeline import inputs_hash, load_cached, run_forecast
from geoloc_studio.forecast.result import ForecastResult, SegmentStats, sky_tracks

__all__ = ["ForecastResult", "SegmentStats", "inputs_hash", "load_cached", "run_forecast", "sky_tracks"]
