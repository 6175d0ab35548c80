"""The forecast of a project: route -> ground -> horizon masks -> satellites -> availability -> segments.

Results are cached in ``PROJECT/cache/forecast.npz``, keyed by a hash of every input file's
bytes and the forecast settings; :func:`load_cached` returns them only while that key matches.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from datetime import UTC

import numpy as np

from geoloc_studio.errors import InputError
from geoloc_studio.forecast.inputs import CACHE_FILE, _settings_snapshot, inputs_hash
from geoloc_studio.forecast.result import ForecastResult, SegmentStats, sample_lengths_m
from geoloc_studio.forecast.segments import assign_ids, chainage_runs, denied_intervals, samples_inside
from geoloc_studio.forecast.visibility import fix_mask, visible_and_dop
from geoloc_studio.progress import Progress, check_cancel, sub_progress


def load_cached(project) -> ForecastResult | None:
    """The cached forecast of ``project`` if it was computed from the current inputs, else None."""
    path = project.root / "cache" / CACHE_FILE
    result = ForecastResult.load(path)
    if result is None or result.inputs_hash != inputs_hash(project):
        return None
    return result


def _epochs(settings) -> np.ndarray:
    start = np.datetime64(settings.start_utc.astimezone(UTC).replace(tzinfo=None), "s")
    end = np.datetime64(settings.end_utc.astimezone(UTC).replace(tzinfo=None), "s")
    step = np.timedelta64(int(settings.step_s), "s")
    times = np.arange(start, end + step, step)
    return times[times <= end]


def forecast_bytes(n_samples: float, n_azimuths: float, n_epochs: float, n_satellites: float) -> float:
    """Peak memory of a forecast, from the arrays it allocates (see :func:`run_forecast`)."""
    rays = n_samples * n_azimuths * 8 * 9  # ray origins, directions, results, bearings (float64)
    grid = n_samples * n_epochs * 34  # usable, blocked, per constellation (int16); 3 DOPs (float32); fix
    sky = n_epochs * n_satellites * (24 + 16)  # ITRS positions (float64) + augmented (float32)
    chunk = 16 * n_epochs * n_satellites * 12 * 8  # one chunk's topocentric vectors and temporaries
    return rays + grid + sky + chunk


def run_forecast(project, progress: Progress | None = None, cancel: threading.Event | None = None,
                 use_cache: bool = True, max_hours: float | None = None,
                 note: Callable[[str], None] | None = None) -> ForecastResult:
    """Forecast GNSS along the project's route; cached in ``PROJECT/cache``.

    Progress goes to ``progress(fraction, message)``; setting ``cancel`` raises
    :class:`CancelledError` at the next step. The proposed segments carry ids that continue
    the project's existing ones; the project itself is not modified (see
    :func:`geoloc_studio.forecast.segments.update_auto_segments`).
    Work estimated above ``max_hours`` (default :data:`geoloc_studio.budget.DEFAULT_MAX_HOURS`)
    is refused before it starts; an estimate over a minute goes to ``note``.
    """
    from geoloc_studio.budget import DEFAULT_MAX_HOURS, forecast_work, ray_cells, require_memory, require_time
    from geoloc_studio.satellites import epoch_problems, load_elements, satellite_ecef_m, stale_warnings
    from geoloc_studio.terrain import (
        LOW_STEP_M,
        antenna_heights_m,
        grid_convergence_deg,
        horizon_masks,
        open_dsm,
        robust_ground_m,
        sky_view_factor,
        unknown_rays,
    )

    key = inputs_hash(project)
    if use_cache:
        cached = load_cached(project)
        if cached is not None:
            if progress:
                progress(1.0, "forecast loaded from cache")
            return cached
    settings = project.model.forecast
    snap = _settings_snapshot(project)
    warnings: list[str] = []
    say = progress or (lambda f, m: None)

    say(0.0, "reading route and element sets")
    from geoloc_studio.route import read_route, resample

    line = read_route(project.resolve(project.model.inputs.route.path), project.model.inputs.route.layer,
                      project.model.crs)
    # Element sets first: a damaged or far-off set is refused before anything is computed.
    element_paths = [project.resolve(p) for p in project.model.inputs.elements]
    sats, _ = load_elements(element_paths, strict=True)
    sat_const = np.array([s.constellation for s in sats])
    if not np.isin(sat_const, settings.constellations).any():
        raise InputError(f"{element_paths[0]}: no satellites of the selected constellations "
                         f"{settings.constellations} in the element sets", element_paths[0])
    far = epoch_problems([s for s in sats if s.constellation in settings.constellations],
                         settings.start_utc, settings.end_utc)
    if far:
        raise InputError("\n".join(far), element_paths[0])
    times = _epochs(settings)
    require_memory(forecast_bytes(line.length_m / settings.sample_spacing_m + 2, 360.0 / settings.azimuth_step_deg,
                                  times.size, len(sats)),
                   f"{project.file}: the forecast of {line.length_m:,.0f} m every {settings.sample_spacing_m:g} m "
                   f"over {times.size} epochs and {len(sats)} satellites",
                   "use a larger forecast.sample_spacing_m, step_s or azimuth_step_deg, or a shorter window",
                   project.file)
    for i, seg in enumerate(project.model.segments):
        if seg.end_m > line.length_m + 0.5:
            raise InputError(f"{project.file}: segments[{i}] {seg.id}: end_m = {seg.end_m:g} lies beyond the route's end "
                             f"({line.length_m:.1f} m); fix it or delete the segment", project.file)
    route = resample(line, settings.sample_spacing_m)
    n = len(route)
    buffer_m = settings.max_distance_m + 10.0
    bounds = (route.x_m.min() - buffer_m, route.y_m.min() - buffer_m, route.x_m.max() + buffer_m, route.y_m.max() + buffer_m)

    say(0.02, "reading DSM window")
    dsm_paths = [project.resolve(p) for p in project.model.inputs.dsm]
    with open_dsm(dsm_paths, crs=project.model.crs) as mosaic:
        mb = mosaic.bounds
        if bounds[2] < mb[0] or bounds[0] > mb[2] or bounds[3] < mb[1] or bounds[1] > mb[3]:
            raise InputError(f"{dsm_paths[0]}: the DSM ({mb[0]:.0f}, {mb[1]:.0f})-({mb[2]:.0f}, {mb[3]:.0f}) does not "
                             f"cover the route ({bounds[0] + buffer_m:.0f}, {bounds[1] + buffer_m:.0f})-"
                             f"({bounds[2] - buffer_m:.0f}, {bounds[3] - buffer_m:.0f}) in {project.model.crs}",
                             dsm_paths[0])
        cells = ray_cells(settings.max_distance_m, mosaic.cell_m, mb)
        require_time(forecast_work(n, 360.0 / settings.azimuth_step_deg, cells, times.size, len(sats)),
                     f"{project.file}: the forecast of {n:,} samples x {times.size:,} epochs x {len(sats)} satellites",
                     "use a larger forecast.step_s, sample_spacing_m or azimuth_step_deg, or a shorter window",
                     DEFAULT_MAX_HOURS if max_hours is None else max_hours, project.file, note)
        dsm = mosaic.read(bounds)
    if project.model.inputs.dtm:
        dtm_path = project.resolve(project.model.inputs.dtm)
        with open_dsm([dtm_path], crs=project.model.crs, kind="DTM") as dtm_mosaic:
            ground = dtm_mosaic.read(bounds).sample(route.x_m, route.y_m)
        ground_method = "dtm"
    else:
        ground = robust_ground_m(dsm, route.x_m, route.y_m)
        ground_method = "dsm-p10-r4m"
    snap["ground_method"] = ground_method
    antenna = antenna_heights_m(dsm, route.x_m, route.y_m, ground, settings.antenna_height_m)
    antenna_z = antenna.z_m
    if (antenna.lifted_m > 0).any():
        warnings.append(f"{int((antenna.lifted_m > 0).sum())} of {n} samples ({chainage_runs(route.chainage_m, antenna.lifted_m > 0)}) "
                        f"stand on a DSM cell up to {antenna.lifted_m.max():.1f} m above the "
                        f"{'DTM' if project.model.inputs.dtm else 'ground found in the DSM'} (a kerb, a quay edge, "
                        "a vehicle in the survey): the antenna was placed on that cell, not inside it")
    covered = antenna.covered
    if covered.any():
        warnings.append(f"{int(covered.sum())} of {n} samples ({chainage_runs(route.chainage_m, covered)}) "
                        f"lie under a DSM surface more than {LOW_STEP_M:g} m above the antenna (a bridge, a tree "
                        "crown, or a building the route crosses): their sky is shut in every direction; check "
                        "the route there")
    if np.isnan(antenna_z).all():
        raise InputError(f"{dsm_paths[0]}: the {'DTM' if project.model.inputs.dtm else 'DSM'} has no heights under any "
                         "route sample (every cell there is nodata)", dsm_paths[0])
    check_cancel(cancel, "forecast")

    say(0.05, "horizon masks")
    conv = grid_convergence_deg(dsm.crs, route.x_m, route.y_m)
    masks = horizon_masks(dsm, route.x_m, route.y_m, antenna_z, settings.azimuth_step_deg, settings.max_distance_m,
                          convergence_deg=conv, progress=sub_progress(progress, 0.05, 0.45), cancel=cancel)
    top_m = float(np.nanmax(dsm.z_m))
    ray_unknown = unknown_rays(masks, antenna_z, top_m, settings.elevation_cutoff_deg)
    unknown = ray_unknown.any(axis=1) | np.isnan(antenna_z)
    if unknown.any():
        warnings.append(f"{int(unknown.sum())} of {n} samples have rays leaving the DSM where a hidden obstruction "
                        f"could matter: flagged unknown unless what the DSM shows already denies them")
    svf = sky_view_factor(masks.horizon_deg)
    check_cancel(cancel, "forecast")

    say(0.45, "satellites")
    root = f"{project.root}/"
    warnings.extend(w.replace(root, "") for w in stale_warnings(sats, settings.start_utc, settings.end_utc))
    sat_ecef = satellite_ecef_m(sats, times)
    selected = np.isin(sat_const, settings.constellations)
    present = [c for c in ("gps", "galileo", "glonass", "beidou", "qzss", "other") if (sat_const == c).any()]

    vis = visible_and_dop(route.lon_deg, route.lat_deg, antenna_z, sat_ecef, sat_const, selected, present,
                          np.nan_to_num(masks.horizon_deg, nan=0.0), settings.azimuth_step_deg,
                          settings.elevation_cutoff_deg, progress=sub_progress(progress, 0.5, 0.95), cancel=cancel,
                          clock_model=settings.clock_model)
    usable, blocked, by_const, pdop, hdop, vdop = vis.usable, vis.blocked, vis.by_constellation, vis.pdop, vis.hdop, vis.vdop

    fix = fix_mask(usable, pdop, settings.min_satellites, settings.max_pdop)
    availability = fix.mean(axis=1)
    min_usable = usable.min(axis=1)
    mean_usable = usable.mean(axis=1).astype(np.float32)

    say(0.96, "segments")
    # Three states: what the DSM shows already denies a sample (hidden obstructions can only make
    # it worse), or it shows a fix but rays leave the DSM where something could hide (unknown),
    # or it shows a fix and nothing can hide (GNSS). Unknown is never counted as denied.
    denied = availability < settings.availability_threshold
    unknown = unknown & ~denied
    intervals = denied_intervals(route.chainage_m, denied, route.length_m, settings.min_segment_length_m,
                                 settings.merge_gap_m, settings.margin_m)
    ids = assign_ids(intervals, project.model.segments)
    lengths = sample_lengths_m(route.chainage_m, route.length_m)
    segments = []
    for seg_id, (s, t) in zip(ids, intervals):
        inside = samples_inside(route.chainage_m, s, t)
        unknown_m = float(lengths[inside][unknown[inside]].sum())
        note = f"{unknown_m:.0f} m unknown (DSM coverage incomplete)" if unknown_m > 0 else ""
        segments.append(SegmentStats(seg_id, s, t, "visual", "auto", note, float(availability[inside].min()),
                                     int(min_usable[inside].min())))
    result = ForecastResult(
        chainage_m=route.chainage_m, x_m=route.x_m, y_m=route.y_m, lon_deg=route.lon_deg, lat_deg=route.lat_deg,
        ground_m=ground, antenna_z_m=antenna_z, times_utc=times.astype("datetime64[s]"),
        azimuths_deg=masks.azimuths_deg, horizon_deg=masks.horizon_deg, covered_m=masks.covered_m, unknown=unknown,
        sky_view_factor=svf, sat_name=np.array([s.name for s in sats]), sat_norad=np.array([s.norad_id for s in sats]),
        sat_constellation=sat_const, sat_ecef_m=sat_ecef, usable=usable, usable_by_constellation=by_const,
        blocked=blocked, pdop=pdop, hdop=hdop, vdop=vdop, availability=availability, min_usable=min_usable,
        mean_usable=mean_usable, segments=segments, route_length_m=route.length_m,
        denied_length_m=float(sum(s.length_m for s in segments)), settings=snap, crs=project.model.crs,
        warnings=warnings, inputs_hash=key,
    )
    result.save(project.cache_dir / CACHE_FILE)
    say(1.0, "forecast done")
    return result
