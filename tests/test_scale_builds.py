"""Map builds of many segments as tasks on a real dask LocalCluster (issue 14, Deliver 3): each task
runs the build stages in its own workspace, the driver alone writes map_builds, a failed segment is
reported and does not stop the others."""

from __future__ import annotations

import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.mapping.mappack import MapPack
from geoloc_studio.project import Project
from mapping_fixtures import Street, write_project

pytestmark = pytest.mark.slow


def _add_segment(root, seg_id: str, start_m: float, end_m: float) -> None:
    # beyond the mapping drive (0-42 m): a build that must fail, next to one that must succeed
    text = (root / "project.toml").read_text()
    (root / "project.toml").write_text(text + f'\n[[segments]]\nid = "{seg_id}"\nstart_m = {start_m}\n'
                                              f'end_m = {end_m}\nmode = "visual"\n')


def test_build_map_all_on_a_local_cluster(tmp_path, capsys):
    write_project(tmp_path, Street(length_m=60))
    _add_segment(tmp_path, "seg-far", 150.0, 170.0)
    code = main(["build-map", str(tmp_path), "--all", "--drive", "mapping", "--spacing-m", "1.0", "--workers", "2"])
    out, err = capsys.readouterr()
    assert code == 1  # one segment failed
    assert "building 2 segment(s) from drive mapping on a LocalCluster of 2 worker(s)" in err
    assert "2/2 segments (100 %)" in err and "ETA" in err
    assert "seg-far: failed:" in err and "1 of 2 segment(s) built" in err
    assert "seg-t: map pack maps/seg-t:" in out
    builds = {b.segment_id: b for b in Project.load(tmp_path).model.map_builds}
    assert builds["seg-t"].status == "done" and builds["seg-t"].map_pack == "maps/seg-t"
    assert builds["seg-t"].stats["points"] == MapPack.open(tmp_path / "maps" / "seg-t").manifest["counts"]["points"]
    assert builds["seg-far"].status == "failed" and builds["seg-far"].stats["error"]
    # each build ran its stages in its own workspace, with its own log
    for seg in ("seg-t", "seg-far"):
        assert (tmp_path / "cache" / "mapping" / f"{seg}--mapping" / "build.log").is_file()
    assert "mappack: done" in (tmp_path / "cache" / "mapping" / "seg-t--mapping" / "build.log").read_text()


@pytest.mark.slow
async def test_app_jobs_tab_shows_cluster_builds(tmp_path):
    """shift+b on the Jobs tab: every visual segment as a task on a real LocalCluster, its progress
    (segments done / total, rate, ETA) and its end in the Jobs tab. A 50 m keyframe spacing makes
    the build fail fast (too few keyframes): the job must say so, and project.toml record it."""
    from app_fixtures import open_and_wait, wait_until
    from geoloc_studio.app.studio import GeolocApp
    from geoloc_studio.mapping.build import BuildConfig
    from geoloc_studio.mapping.keyframes import KeyframeConfig

    write_project(tmp_path, Street(length_m=60))
    app = GeolocApp(tmp_path, build_config=BuildConfig(keyframes=KeyframeConfig(spacing_m=50.0)))
    messages: list[str] = []
    async with app.run_test(size=(160, 50)) as pilot:
        await open_and_wait(pilot, checks=False)
        await wait_until(pilot, lambda: app.session.drives is not None, what="the drives")
        await pilot.press("6", "B")

        def ended() -> bool:
            messages.extend(j.message for j in app.session.jobs.values())
            return any(j.status in ("done", "failed", "cancelled") for j in app.session.jobs.values())

        await wait_until(pilot, ended, 600, "the cluster builds")
        await pilot.pause(0.2)
        job = next(iter(app.session.jobs.values()))
        assert job.status == "failed" and job.drive == "mapping"
        assert job.segment_id == "1 segment(s) on a local cluster"
        assert "0 of 1 segment(s) built; seg-t:" in job.error
        assert any("1/1 segments (100 %)" in m and "ETA" in m for m in messages), messages
        assert "0 of 1 segment(s) built" in str(app.main.query_one("#job-numbers").render())
    build = Project.load(tmp_path).model.map_builds[0]
    assert (build.segment_id, build.drive, build.status) == ("seg-t", "mapping", "failed")
