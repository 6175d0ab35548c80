"""GNSS forecast: visibility behind horizon masks, DOP, availability, denied segments, cached pipeline.

Entry points: `run_forecast` (cached by `load_cached`) -> `ForecastResult`; `sky_tracks` of one
sample; `visible_and_dop` (the visibility loop); the segment edits (`update_auto_segments`, ...);
`predict_storage`, the map storage the visual segments need.

The names load on first use (PEP 562): the app's first full screen imports the numpy-free
modules (``inputs``, ``glance``, ``segments``, ``summary``) without the numeric ones.
"""

from __future__ import annotations

import importlib

_HOME = {
    "inputs_hash": "pipeline", "load_cached": "pipeline", "run_forecast": "pipeline",
    "ForecastResult": "result", "sky_tracks": "result", "SegmentStats": "glance",
    "add_segment": "segments", "delete_segment": "segments", "merge_segments": "segments",
    "split_segment": "segments", "update_auto_segments": "segments",
    "StoragePrediction": "summary", "predict_storage": "summary", "visual_length_m": "summary",
    "Visibility": "visibility", "dop": "visibility", "fix_mask": "visibility", "visible_and_dop": "visibility",
}

__all__ = [
    "ForecastResult", "SegmentStats", "StoragePrediction", "Visibility", "add_segment", "delete_segment", "dop",
    "fix_mask", "inputs_hash", "load_cached", "merge_segments", "predict_storage", "run_forecast", "sky_tracks",
    "split_segment", "update_auto_segments", "visible_and_dop", "visual_length_m",
]


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
