"""Pilot-driven Drives and Jobs panels: real MCAP drives, real map build jobs, the project file."""

from __future__ import annotations

import io
import shutil

import numpy as np
import pytest
import tomlkit

from app_fixtures import SAMPLE, open_and_wait, wait_until, write_poor_gnss_project
from geoloc_studio.app.screens.build import BuildScreen
from geoloc_studio.app.studio import GeolocApp
from geoloc_studio.drives.coverage import coverage_for
from geoloc_studio.drives.info import drive_info
from geoloc_studio.project import Project

SIZE = (160, 50)
CLIP = SAMPLE / "drives" / "clip_foxglove.mcap"  # committed; the big sample drives may not exist


def _with_drives(folder) -> None:
    """Register the committed Foxglove clip and a sample drive whose file is not there."""
    (folder / "drives").mkdir(exist_ok=True)
    shutil.copy(CLIP, folder / "drives" / "clip_foxglove.mcap")
    doc = tomlkit.parse((folder / "project.toml").read_text())
    drives = tomlkit.aot()
    for name in ("clip_foxglove", "mapping"):
        t = tomlkit.table()
        t["name"] = name
        t["path"] = f"drives/{name}.mcap"
        drives.append(t)
    doc["inputs"]["drives"] = drives
    (folder / "project.toml").write_text(tomlkit.dumps(doc))


def _shown(static) -> str:
    """A Static's content as plain text, the way the terminal shows it (tables included)."""
    from rich.console import Console

    console = Console(width=400, file=io.StringIO(), color_system=None)
    console.print(static.content)
    return console.file.getvalue()


def _cells(table) -> list[list[str]]:
    return [[str(c) for c in table.get_row_at(r)] for r in range(table.row_count)]


async def open_on_drives_tab(pilot) -> None:
    """Open the project, wait until its drives are read (in the background), show the Drives tab."""
    await open_and_wait(pilot, checks=False)
    await wait_until(pilot, lambda: pilot.app.session.drives is not None, what="the drives")
    await pilot.press("5")
    await pilot.pause()


async def _map_track(pilot):
    """The track the Route map draws (its tab shown, as hidden tabs redraw when shown), back on Drives."""
    await pilot.press("2")
    track = pilot.app.main.query_one("#map").track
    await pilot.press("5")
    return track


async def test_drives_panel_table_missing_file_coverage_and_track(forecast_project, monkeypatch):
    _with_drives(forecast_project)
    monkeypatch.chdir(forecast_project.parent)  # the hint names the project as the user would type it
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_on_drives_tab(pilot)
        rows = _cells(app.main.query_one("#drives-table"))
        assert [r[0] for r in rows] == ["clip_foxglove", "mapping"]
        info = drive_info(CLIP)
        clip = rows[0]
        assert clip[5] == "drives/clip_foxglove.mcap" and clip[4] == f"{CLIP.stat().st_size / 1e6:.1f} MB"
        assert clip[3].startswith(info.start_utc.replace("T", " ")[:19]) and clip[1] == str(info.image["decodable"])
        shares = {k: v / info.gnss["count"] for k, v in info.gnss["status"].items()}
        assert f"none {shares['no fix']:.0%}" in clip[2] and f"single {shares['fix']:.0%}" in clip[2]
        # The missing sample drive: marked in the table, and the panel says how to generate it.
        assert [rows[1][1], rows[1][5]] == ["missing", "drives/mapping.mcap"]
        problems = _shown(app.main.query_one("#drives-problems"))
        assert "generate it: geoloc-studio drive generate-sample canyon --only mapping" in problems

        # Coverage: per segment, the clip's frames inside it (with margin), as the domain counts them.
        d = app.session.drive("clip_foxglove")
        segs = sorted(app.session.segments, key=lambda s: s.start_m)
        expected = coverage_for(d.frame_chainage_m, segs, "clip_foxglove", app.session.settings.margin_m)
        cov = app.main.query_one("#coverage-table")
        assert [str(c.label) for c in cov.columns.values()] == ["segment", "start m", "end m", "mode", "clip_foxglove", "map build"]
        got = {r[0]: r[4] for r in _cells(cov)}
        # The clip's fixes are single-point (0.67 m sigma): no build can place its frames on the
        # route (that needs RTK-grade fixes), so coverage shows none, as the build would find.
        assert expected and all(e.frames == 0 for e in expected)
        for e in expected:
            assert got[e.segment_id] == (f"{e.frames} ({e.covered_share:.0%})" if e.frames else "0")

        # The selected drive's track is on the route map; d hides and shows it.
        track = await _map_track(pilot)
        assert app.session.drive_selected == "clip_foxglove" and len(track.x_m) == info.gnss["count"]
        np.testing.assert_array_equal(track.status, d.fix_status)
        assert np.isfinite(track.x_m).sum() > 0
        await pilot.press("d")
        assert await _map_track(pilot) is None
        await pilot.press("d")
        assert await _map_track(pilot) is not None
        # Picking the missing drive draws no track and says why.
        await pilot.press("down")
        assert app.session.drive_selected == "mapping"
        assert any("mapping" in str(n.message) for n in app._notifications)
        assert await _map_track(pilot) is None

    # Reopening reads no MCAP: the scan comes from the cache (keyed by the file's size and time).
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        assert app.session.drive("clip_foxglove").cached


async def test_drive_add_from_the_app_saves_only_the_drive(forecast_project, tmp_path):
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        assert app.session.history.dirty  # the cached forecast's proposals are not saved yet
        await pilot.press("5")
        assert "no drives yet" in _shown(app.main.query_one("#drives-help"))

        # A file that is not there: a readable error, nothing recorded.
        app.main.query_one("#drive-add-path").value = str(tmp_path / "nope.mcap")
        app.main.query_one("#drive-add").press()
        await wait_until(pilot, lambda: any("drive add" in t for _, t in app.main.query_one("#log-panel").entries),
                         what="the error")
        # (the input checks log their findings meanwhile: look at the drive-add line, not the last one)
        assert any("drive add" in t and "no such file" in t for _, t in app.main.query_one("#log-panel").entries)
        assert Project.load(forecast_project).model.inputs.drives == []

        outside = tmp_path / "recordings" / "clip.mcap"
        outside.parent.mkdir()
        shutil.copy(CLIP, outside)
        app.main.query_one("#drive-add-path").value = str(outside)
        app.main.query_one("#drive-add-name").value = "morning"
        app.main.query_one("#drive-add-path").focus()
        await pilot.press("enter")
        await wait_until(pilot, lambda: app.session.drives and app.session.drives[0].name == "morning", what="the new drive")
        saved = Project.load(forecast_project).model
        # outside the project folder: stored absolute, so a moved project keeps it (issue 12)
        assert [(d.name, d.path) for d in saved.inputs.drives] == [("morning", outside.resolve().as_posix())]
        assert saved.inputs.drives[0].topics["image"] == drive_info(outside).topics["image"]
        # The drive add saved the drive, not the unsaved segment edits.
        assert saved.segments == [] and app.session.history.dirty
        assert app.session.drive_selected == "morning" and await _map_track(pilot) is not None
        assert app.main.query_one("#drive-add-path").value == ""
        assert app.focused is app.main.query_one("#drives-table")


async def test_build_job_fails_fast_with_a_clear_error_and_keeps_unsaved_edits(tmp_path):
    root = write_poor_gnss_project(tmp_path / "poor")
    app = GeolocApp(root)
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        assert app.session.drives[0].frames == 50
        await pilot.press("4")
        # An unsaved edit elsewhere: a new segment at the cursor (route start).
        await pilot.press("a")
        added = app.session.selected_id
        assert added != "seg-001" and app.session.history.dirty
        # A segment that is not in project.toml yet cannot be built: the job reads the file.
        await pilot.press("b")
        assert not isinstance(app.screen, BuildScreen)
        assert any("save first" in n.message for n in app._notifications)

        app.session.selected_id = "seg-001"
        await pilot.press("b")
        assert isinstance(app.screen, BuildScreen)
        # The dialog counts the frames the build can place (the drive's fixes are too poor): it
        # promised "50 frames ... default" and the build then found none (issue 15).
        offered = [str(o.prompt) for o in app.screen.query_one("#build-drives").options]
        assert offered == ["poor: no frames in seg-001 ± margin (the build will fail)"]
        await pilot.press("enter")  # the one drive
        await wait_until(pilot, lambda: any(j.status == "failed" for j in app.session.jobs.values()), 60, "the job to fail")

        def failure_shown() -> bool:
            # The tab switch, the job's panels and the log entry land after the job's status.
            rows = _cells(app.main.query_one("#jobs-table"))
            return (app.main.query_one("#tabs").active == "jobs" and bool(rows) and rows[0][3] == "failed"
                    and "keyframes: only 0 frames" in _shown(app.main.query_one("#job-numbers"))
                    and "failed: keyframes" in _shown(app.main.query_one("#job-log"))
                    and any(level == "error" and "failed: keyframes" in text
                            for level, text in app.main.query_one("#log-panel").entries)
                    and bool(app.session.project.model.map_builds))

        await wait_until(pilot, failure_shown, 60, "the failed job shown")
        assert app.main.query_one("#tabs").active == "jobs"
        job = app.session.jobs[1]
        assert (job.segment_id, job.drive, job.status) == ("seg-001", "poor", "failed")
        assert "keyframes: only 0 frames of the drive fall in chainage" in job.error
        row = _cells(app.main.query_one("#jobs-table"))[0]
        assert row[:4] == ["#1", "seg-001", "poor", "failed"] and "keyframes: only 0 frames" in row[5]
        assert "keyframes: only 0 frames" in _shown(app.main.query_one("#job-numbers"))
        log_text = _shown(app.main.query_one("#job-log"))
        assert "build seg-001 from drive poor: started" in log_text and "failed: keyframes" in log_text
        assert any(level == "error" and "failed: keyframes" in text for level, text in app.main.query_one("#log-panel").entries)

        # The job wrote map_builds into project.toml; the app took them into its model, its edits unsaved.
        disk = Project.load(root).model
        assert [(b.segment_id, b.status) for b in disk.map_builds] == [("seg-001", "failed")]
        assert [s.id for s in disk.segments] == ["seg-001"]
        assert app.session.project.model.map_builds == disk.map_builds
        assert app.session.history.dirty and added in [s.id for s in app.session.segments]
        await pilot.press("5")  # a hidden tab redraws when shown
        assert "failed ← poor" in _cells(app.main.query_one("#coverage-table"))[-1][-1]

        # Saving writes the edits and keeps the job's record.
        await pilot.press("ctrl+s")
        disk = Project.load(root).model
        assert sorted(s.id for s in disk.segments) == sorted(["seg-001", added])
        assert [(b.segment_id, b.status) for b in disk.map_builds] == [("seg-001", "failed")]


@pytest.mark.slow
def test_a_job_that_has_ended_keeps_its_first_final_copy():
    # A build that fails at once has ended before its submitter makes its own copy of it; that copy
    # arrived after the job's own and replaced it (the failed-build snapshot flaked on the time
    # stamps it had masked in the first copy).
    import dataclasses

    from geoloc_studio.app.session import JobView, Session

    s = Session(None)
    first = JobView(1, "seg-001", "poor", "failed", 0.0, "keyframes", "only 0 frames", log_tail=("masked",))
    s.take_job_view(first)
    assert not s.take_job_view(dataclasses.replace(first, log_tail=("read again",)))[0]  # nothing to redraw
    assert s.jobs[1] is first


async def test_real_build_shows_progress_and_the_pack_numbers(tmp_path):
    from geoloc_studio.mapping.build import BuildConfig
    from geoloc_studio.mapping.keyframes import KeyframeConfig
    from geoloc_studio.mapping.mappack import MapPack
    from mapping_fixtures import Street, write_project

    write_project(tmp_path, Street(length_m=60))
    app = GeolocApp(tmp_path, build_config=BuildConfig(keyframes=KeyframeConfig(spacing_m=1.0)))
    seen: list[tuple[str, float]] = []
    async with app.run_test(size=SIZE) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        await pilot.press("4", "b")
        assert isinstance(app.screen, BuildScreen)
        await pilot.press("enter")  # default: the first drive covering seg-t (mapping)

        def progressed() -> bool:
            for j in app.session.jobs.values():
                seen.append((j.status, j.fraction))
            return any(j.status in ("done", "failed") for j in app.session.jobs.values())

        await wait_until(pilot, lambda: any(j.status == "running" for j in app.session.jobs.values()), 60, "the start")
        # Quitting while a build runs asks for a second q (which would cancel it).
        await pilot.press("q")
        # (Waited for: under load the pilot returned before the async quit action had run.)
        await wait_until(pilot, lambda: any("press q again" in n.message for n in app._notifications), 10, "the warning")
        assert app.is_running
        await wait_until(pilot, progressed, 600, "the build")

        def pack_shown() -> bool:
            # The pack's numbers, the table's 100 % and the recorded build land after the job's status.
            rows = _cells(app.main.query_one("#jobs-table"))
            builds = app.session.project.model.map_builds
            return (bool(rows) and "100%" in rows[0][4] and "MB" in _shown(app.main.query_one("#job-numbers"))
                    and bool(builds) and builds[0].status == "done")

        await wait_until(pilot, pack_shown, 60, "the pack's numbers shown")
        job = app.session.jobs[1]
        assert (job.drive, job.status) == ("mapping", "done"), job.error
        # Progress went through running states between 0 and 1 before it finished.
        assert any(s == "running" and 0.0 < f < 1.0 for s, f in seen)
        manifest = MapPack.open(tmp_path / "maps" / "seg-t").manifest
        numbers = _shown(app.main.query_one("#job-numbers"))
        assert f"{manifest['counts']['points']:,}" in numbers
        assert f"{manifest['counts']['tiles']:,}" in numbers
        assert f"{manifest['bytes']['total'] / 1e6:.2f} MB" in numbers
        # Both rates, each named (issue 13 item 5): the segment's and the mapped length's.
        assert f"per 100 m of segment  {manifest['bytes_per_100m_segment'] / 1e6:.3f} MB" in numbers
        assert f"per 100 m mapped      {manifest['bytes_per_100m'] / 1e6:.3f} MB" in numbers
        assert f"{manifest['georef']['rmse_m']:.3f} m" in numbers
        assert "100%" in _cells(app.main.query_one("#jobs-table"))[0][4]
        build = app.session.project.model.map_builds[0]
        assert (build.status, build.map_pack) == ("done", "maps/seg-t")
        assert build.stats["points"] == manifest["counts"]["points"]


async def test_progress_posted_late_by_a_cancelled_drives_read_leaves_the_line_alone(forecast_project):
    """A re-read cancels the old read (the worker is exclusive), whose thread runs on through
    inspect_project_drives: what it posts after the new read is done used to overwrite the line the
    new read ended with. Driven in that order here (as the forecast's late progress is)."""
    import threading

    from textual.worker import WorkerState

    from geoloc_studio.app.messages import DrivesProgress
    from geoloc_studio.app.panes.drives import DrivesPane

    _with_drives(forecast_project)
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_on_drives_tab(pilot)
        pane = app.main.pane(DrivesPane)
        pane.read_drives()
        old = pane._read_worker
        pane.read_drives()  # the re-read (as after adding a drive): cancels the first
        new = pane._read_worker
        assert old is not new
        await wait_until(pilot, lambda: new.state == WorkerState.SUCCESS, 120, "the re-read")
        # The re-read's end is handled before a callback queued behind it on the same pane.
        done = threading.Event()
        pane.call_later(done.set)
        await wait_until(pilot, done.is_set, 30, "the re-read handled")
        assert old.is_cancelled
        status = str(pane.panel.status_line.render())
        assert status == "1 of 2 drive(s) missing or unreadable"
        # What the old read's thread posted on its way through the drives, after all that.
        late = threading.Thread(target=pane.post_message,
                                args=(DrivesProgress(old, 0.5, "drive mapping: missing"),))
        late.start()
        late.join()
        handled = threading.Event()
        pane.call_later(handled.set)
        await wait_until(pilot, handled.is_set, 30, "the late message handled")
        assert str(pane.panel.status_line.render()) == status
        assert not pane.panel.bar.display


async def test_a_re_read_stops_the_old_read_and_never_shows_it_failed(forecast_project):
    """The read a re-read replaces is told to stop at its next drive (not read to the end for
    nothing), and its cancellation is not shown: no "reading the drives failed: cancelled" and no
    empty table between the two reads."""
    from textual.worker import WorkerState

    from geoloc_studio.app.panes.drives import DrivesPane

    n_drives = 6  # ~0.3 s each: the re-read lands while the first read is on its first drives
    (forecast_project / "drives").mkdir(exist_ok=True)
    doc = tomlkit.parse((forecast_project / "project.toml").read_text())
    drives = tomlkit.aot()
    for k in range(n_drives):
        shutil.copy(CLIP, forecast_project / "drives" / f"clip{k}.mcap")
        drives.append(tomlkit.item({"name": f"clip{k}", "path": f"drives/clip{k}.mcap"}))
    doc["inputs"]["drives"] = drives
    (forecast_project / "project.toml").write_text(tomlkit.dumps(doc))
    app = GeolocApp(forecast_project)
    async with app.run_test(size=SIZE) as pilot:
        await open_on_drives_tab(pilot)
        pane = app.main.pane(DrivesPane)
        lines, taken, workers = [], [], []
        show_line, take = pane.panel.progress, app.session.take_drives

        def recording_line(fraction, text, *args):
            lines.append(text)
            if text.startswith("drive clip") and len(workers) == 1:
                pane.read_drives()  # the re-read (as after adding a drive), its thread on its first drives
                workers.append(pane._read_worker)
            return show_line(fraction, text, *args)

        def recording_take(drives, *args):
            taken.append(len(drives))
            return take(drives, *args)

        pane.panel.progress, app.session.take_drives = recording_line, recording_take
        pane.read_drives()
        old, old_cancel = pane._read_worker, pane._read_cancel
        workers.append(old)
        await wait_until(pilot, lambda: len(workers) == 2, 60, "the re-read")
        new = workers[1]
        assert old_cancel.is_set() and not pane._read_cancel.is_set()
        await wait_until(pilot, lambda: new.state == WorkerState.SUCCESS, 120, "the re-read")
        await wait_until(pilot, lambda: taken, 30, "the re-read's drives taken")
        await pilot.pause()
        assert old.state == WorkerState.CANCELLED
        assert not [t for t in lines if "failed" in t], lines
        assert taken == [n_drives]
        assert pane.table.row_count == n_drives


async def test_drives_columns_that_tell_drives_apart_fit_80_columns(forecast_project):
    _with_drives(forecast_project)
    app = GeolocApp(forecast_project)
    async with app.run_test(size=(80, 24)) as pilot:
        await open_on_drives_tab(pilot)
        table = app.main.query_one("#drives-table")
        header = table.render_line(0).text
        # frames and fix shares fell off the right edge behind the file path (issue 15)
        assert "frames" in header and "GNSS fixes" in header
        assert "missing" in table.render_line(2).text
        # ... and the size too: the fix shares and the time span shorten below 120 columns
        clip = table.render_line(1).text
        assert "size" in header and f"{CLIP.stat().st_size / 1e6:.1f} MB" in clip, (header, clip)
        start = drive_info(CLIP).start_utc
        assert f"{start[5:10]} {start[11:16]} +" in clip and "single" not in clip
        # and back to the full cells when the terminal grows
        await pilot.resize_terminal(160, 40)
        await pilot.pause()
        assert "single" in table.render_line(1).text and start[:4] in table.render_line(1).text
