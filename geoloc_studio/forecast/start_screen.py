"""The screen a fresh start of the app draws for a project, as plain data (no Textual, no numpy).

One function, :func:`start_screen`, computes it from the project as saved and its forecast's
glance: the Overview's project and inputs, whether a forecast is cached, its summary, the
settings as text, and the status line (name, unsaved, cursor, selected segment). The app keeps
it for the next start (:mod:`geoloc_studio.screen_glance`), which draws it before the project
model loads. It is kept by whoever writes ``project.toml``, each with this same function: the
app when a project opens and at every save (never from the live session, whose cursor,
selection and unsaved edits a fresh start does not have), the CLI commands that save the
project, and a map build recording itself in ``map_builds``. So the start after any of them is
a warm start, not the cold one that waits for the project model.

Here, below the app, because the map builds (``mapping``) write the project file too and may not
import the app; the app's Overview and session draw these same rows from these functions.
"""

from __future__ import annotations

import contextlib
import threading
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from geoloc_studio.errors import GeolocError
from geoloc_studio.forecast.glance import GLANCE_FILE


@dataclass(frozen=True)
class SlotSummary:
    """The GLONASS slots row of the Overview: its text is ``str()``; the panel lays the pairs out
    in columns, so that a slot and its vehicle (``R12 758``) are never split across two lines."""

    head: str
    pairs: tuple[str, ...]  # "R01 730": slot, then the vehicle holding it
    notes: tuple[str, ...]  # the vehicles that keep their number, and why

    def __str__(self) -> str:
        return self.head + ", ".join(self.pairs) + "".join(f"; {n}" for n in self.notes)


def glance_path(project) -> Path:
    """Where the project's forecast glance is kept."""
    return project.root / "cache" / GLANCE_FILE


def fitting_glance(project):
    """The forecast's glance (``forecast.glance.ForecastGlance``) if it was made from the project's
    current inputs and settings (every input file hashed, as at an open), else None."""
    from geoloc_studio.forecast.glance import load_glance
    from geoloc_studio.forecast.inputs import inputs_hash

    return load_glance(glance_path(project), inputs_hash(project))


def format_value(value) -> str:
    """A setting's value as the Overview's settings show it."""
    if isinstance(value, datetime):
        return value.strftime("%Y-%m-%dT%H:%M:%SZ")
    if isinstance(value, list):
        return ", ".join(value)
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def field_names() -> list[str]:
    """The forecast settings' fields in the model's order."""
    from geoloc_studio.project import ForecastSettings

    return list(ForecastSettings.model_fields)


def settings_rows(settings) -> list[tuple[str, str]]:
    """Each setting's name and value (``ForecastSettings``) as the Overview shows it."""
    return [(name, format_value(getattr(settings, name))) for name in field_names()]


def head_of(project) -> tuple[str, str, str, list[tuple[str, str]]]:
    """The project's name, folder, description and inputs as the Overview shows them (the CRS unmarked)."""
    m = project.model
    route = m.inputs.route.path + (f" [{m.inputs.route.layer}]" if m.inputs.route.layer else "")
    return (m.name, project.root.name, m.description,
            [("CRS", m.crs), ("route", route), ("DSM", ", ".join(m.inputs.dsm)), ("DTM", m.inputs.dtm or ""),
             ("elements", ", ".join(m.inputs.elements)), ("drives", ", ".join(d.name for d in m.inputs.drives) or "none")])


def opening_segments(segments: list, forecast) -> tuple[list, bool]:
    """The segments a project opens with, and whether they are the cached forecast's proposals
    (``forecast``: its result or glance; a project without segments takes them, unsaved)."""
    if forecast is not None and not segments and forecast.segments:
        from geoloc_studio.forecast.segments import update_auto_segments

        return update_auto_segments([], forecast.segments)[0], True
    return list(segments), False


def glonass_summary(glance) -> SlotSummary | None:
    """The Overview's GLONASS row: how many GLONASS satellites have a slot, each slot's vehicle,
    and the vehicles kept unlabelled with the reason (None when the forecast has no GLONASS)."""
    if glance is None or not glance.glonass:
        return None
    held = sorted((x.slot, x.label, x.vehicle) for x in glance.glonass if x.slot)
    return SlotSummary(
        f"{len(held)} of {len(glance.glonass)} in a slot by their orbit (ICD nominal slots, within 10°): ",
        tuple(f"{label} {vehicle}" for _, label, vehicle in held),
        tuple(f"{x.vehicle} keeps its number: {x.reason}" for x in glance.glonass if not x.slot),
    )


def summary_rows(length_m: float, segments: list, settings, map_builds, glance) -> list[tuple[str, str | SlotSummary]]:
    """The Overview's summary: the route (``length_m``), the segments, the storage their maps
    need, and the forecast's numbers from its glance (None: no forecast)."""
    from geoloc_studio.forecast.summary import predict_storage

    visual = [x for x in segments if x.mode == "visual"]
    denied = sum(x.end_m - x.start_m for x in visual)
    rows: list[tuple[str, str | SlotSummary]] = [
        ("route length", f"{length_m:,.0f} m"),
        ("visual (GNSS-denied) length", f"{denied:,.0f} m  ({denied / length_m:.1%} of the route)" if length_m else "-"),
        ("segments", f"{len(segments)} ({len(visual)} visual)"),
        ("predicted map-pack storage", predict_storage(denied, map_builds or ()).text()),
    ]
    if glance is not None:
        rows.append(("forecast", f"{glance.n_samples} samples x {glance.n_epochs} epochs, {glance.n_satellites} satellites"))
        glonass = glonass_summary(glance)
        if glonass:
            rows.append(("GLONASS slots", glonass))
        if glance.n_unknown:
            rows.append(("unknown (DSM too small)", f"{glance.unknown_length_m:,.0f} m, {glance.n_unknown} samples: "
                                                    "neither denied nor open; add DSM tiles (see the checks)"))
        if settings is not None and glance.outdated_for(settings):
            rows.append(("out of date", "the settings changed since this forecast: press f to re-run it"))
        for w in glance.warnings:
            rows.append(("warning", w))
    return rows


def start_screen(project, glance, route_length_m: float | None = None) -> dict | None:
    """What a fresh start of ``project`` (validated; as saved) draws before anything is pressed,
    in the JSON shape :mod:`geoloc_studio.screen_glance` keeps.

    ``glance``: the project's forecast glance if it fits the project (:func:`fitting_glance`),
    else None; ``route_length_m``: the route's length where the caller has read the route. None
    when neither gives the route length: a start without a fitting forecast reads the route
    (PROJ), which this does not, so there is no screen to keep."""
    length_m = glance.last_chainage_m if glance is not None else route_length_m
    if length_m is None:
        return None
    model = project.model
    segments, proposed = opening_segments(model.segments, glance)
    summary = summary_rows(length_m, segments, model.forecast, model.map_builds, glance)
    return {
        # The cursor starts on the first sample (chainage 0), the first segment selected; proposals
        # taken from the forecast are not saved yet.
        "status": [model.name, proposed, 0.0, segments[0].id if segments else None],
        "overview": {
            "head": list(head_of(project)),
            "cached": glance is not None,
            "summary": [[k, v if isinstance(v, str) else {"head": v.head, "pairs": list(v.pairs), "notes": list(v.notes)}]
                        for k, v in summary],
            "settings": settings_rows(model.forecast),
        },
    }


def keep(project, screen: dict | None) -> None:
    """Keep ``screen`` (:func:`start_screen` of ``project``) for the project's next start; None:
    keep none (a stale one would not fit anyway; removed so that nothing stale lies about)."""
    from geoloc_studio.screen_glance import forget_screen, save_screen

    if screen is None:
        forget_screen(project)
    else:
        save_screen(project, glance_path(project), screen)


def keep_start_screen(project, route_length_m: float | None = None) -> None:
    """After ``project`` was written (or its forecast recomputed): keep the screen its next start
    draws, so that start is warm. ``project`` as just saved; the forecast's glance is read here
    only if it fits the saved project (its inputs hashed, as an open does). A screen that cannot
    be kept (a read-only cache) only leaves the next start cold: never an error of the save."""
    with contextlib.suppress(OSError, GeolocError):
        keep(project, start_screen(project, fitting_glance(project), route_length_m))


def keep_start_screen_later(project, route_length_m: float | None = None) -> threading.Thread:
    """:func:`keep_start_screen` in a thread of its own, on a copy of ``project`` as it is now
    (its model and the text it was saved as, taken together): hashing the inputs (every DSM
    tile's bytes) must not hold up the app's key that saved. Not a daemon: an app quit right
    after a save still keeps the screen. Returns the thread (tests join it)."""
    from geoloc_studio.project import Project

    copy = Project(project.root, project.model.model_copy(deep=True), text=project.text)
    thread = threading.Thread(target=keep_start_screen, args=(copy, route_length_m), name="keep the start screen")
    thread.start()
    return thread
