"""The viser server and `geoloc-studio view`: nodes sent, 127.0.0.1 only, busy ports, and one real
headless-Chromium load of the page (skipped only when /usr/bin/chromium is absent)."""

from __future__ import annotations

import io
import socket
import urllib.request

import numpy as np
import pytest

from geoloc_studio.cli.main import main
from geoloc_studio.forecast.pipeline import run_forecast
from geoloc_studio.project import Project
from geoloc_studio.viewer.browser import chromium_path, is_blank
from geoloc_studio.viewer.scene import build_scene
from geoloc_studio.viewer.server import PortBusyError, Viewer, ViewState, free_port
from viewer_fixtures import write_project

needs_chromium = pytest.mark.skipif(chromium_path() is None,
                                    reason="/usr/bin/chromium is absent (Debian package 'chromium'; .ci/install adds it as root)")


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    return Project.load(write_project(tmp_path_factory.mktemp("viewer"), "EPSG:32756"))


@pytest.fixture(scope="module")
def viewer(project):
    forecast = run_forecast(project)
    v = Viewer(build_scene(project, forecast=forecast), project=project, forecast=forecast, port=0,
               state=ViewState(point_budget=5000))
    yield v
    v.close()


def _listening(port: int) -> list[str]:
    """Local addresses of the sockets listening on ``port`` (from /proc/net/tcp)."""
    out = []
    with open("/proc/net/tcp") as f:
        lines = f.read().splitlines()[1:]
    for line in lines:
        local, state = line.split()[1], line.split()[3]
        ip_hex, port_hex = local.split(":")
        if state == "0A" and int(port_hex, 16) == port:
            out.append(socket.inet_ntoa(bytes.fromhex(ip_hex)[::-1]))
    return out


def test_page_is_served_on_loopback_only(viewer):
    assert viewer.url == f"http://127.0.0.1:{viewer.port}/"
    with urllib.request.urlopen(viewer.url, timeout=10) as r:
        assert r.status == 200 and b"<html" in r.read().lower()
    assert _listening(viewer.port) == ["127.0.0.1"]


def test_nodes_budget_and_colours(viewer):
    sc = viewer.scene
    assert viewer.drawn_points == 5000 and sc.point_count == 20000
    assert sum(len(h.points) for h in viewer._point_handles) == 5000
    assert viewer.max_message_bytes == max(len(h.points) for h in viewer._point_handles) * 15
    names = {h.name for h in viewer._point_handles}
    assert all(n.startswith("/maps/seg-a/") for n in names) and len(names) == len(viewer._point_handles)
    assert len(viewer._frustum_handles) == 50 and len(viewer._qa_handles) == 3  # ok, failed, error vectors
    assert {h.name for h in viewer._route_handles} >= {"/route/line", "/route/labels/seg-a", "/route/labels/seg-b"}
    assert "5,000 of 20,000 points drawn" in viewer.gui_counts.content
    pts = viewer._point_handles[0].points
    assert pts.dtype == np.float32 and np.abs(pts).max() < 600
    # colour by tile: one colour per tile; by height: a ramp
    viewer.gui_colour.value = "tile"
    viewer._redraw_points()
    assert len(np.unique(viewer._point_handles[0].colors.reshape(-1, 3), axis=0)) == 1
    viewer.gui_colour.value = "height"
    viewer._redraw_points()
    assert len(np.unique(viewer._point_handles[0].colors.reshape(-1, 3), axis=0)) > 20
    viewer.gui_budget.value = 20000
    viewer._redraw_points()
    assert viewer.drawn_points == 20000
    assert viewer._sky_handles == []  # off by default while there are map points to look at
    viewer.gui_sky.value = True
    viewer._draw_sky()
    assert "usable" in viewer.gui_sky_text.content and [h.name for h in viewer._sky_handles] == ["/sky/rays", "/sky/mask"]
    viewer.gui_surface.value = True
    viewer._draw_surface()
    assert [h.name for h in viewer._surface_handles] == ["/surface/ground", "/surface/buildings"]


def test_busy_port_is_named_and_port_zero_picks_one(project, capsys):
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(PortBusyError, match=f"port {port} on 127.0.0.1 is already in use"):
            free_port("127.0.0.1", port)
        assert main(["view", str(project.root), "--host", "0.0.0.0", "--port", str(port)]) == 1
    err = capsys.readouterr().err
    assert f"port {port} on 0.0.0.0 is already in use" in err
    assert free_port("127.0.0.1", 0) > 0


def test_an_ipv6_host_is_bound_and_its_url_is_bracketed():
    if not socket.has_ipv6:
        pytest.skip("this machine has no IPv6")
    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError:
        pytest.skip("no ::1 on this machine")
    port = free_port("::1", 0)
    assert port > 0
    with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as s:
        s.bind(("::1", 0))
        s.listen()
        busy = s.getsockname()[1]
        with pytest.raises(PortBusyError, match=f"port {busy} on ::1 is already in use"):
            free_port("::1", busy)


def test_busy_port_is_said_before_the_forecast_and_port_zero_is_named(tmp_path, capsys, monkeypatch):
    import geoloc_studio.viewer.launch as launch

    root = write_project(tmp_path / "p", with_pack=False)
    opened = []
    monkeypatch.setattr(launch, "project_forecast", lambda *a, **k: opened.append(a) or None)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["view", str(root), "--port", str(port)]) == 1
    assert f"port {port} on 127.0.0.1 is already in use" in capsys.readouterr().err and opened == []
    # a malformed --epoch is a usage error, found before the forecast too
    assert main(["view", str(root), "--epoch", "garbage", "--port", "0"]) == 2
    assert "--epoch: epoch 'garbage': not an ISO 8601 time" in capsys.readouterr().err and opened == []
    # --host 0.0.0.0 --port 0: the warning names the port the viewer is then given, not 0
    from geoloc_studio.errors import GeolocError

    given = []

    def stop(project, segments, host, port, **kw):
        given.append(port)
        raise GeolocError("stopped before serving")

    monkeypatch.setattr(launch, "open_viewer", stop)
    assert main(["view", str(root), "--host", "0.0.0.0", "--port", "0"]) == 1
    (port,) = given
    assert port > 0 and f"anyone who can reach this machine on port {port} can read the map" in capsys.readouterr().err


@needs_chromium
def test_headless_chromium_draws_the_scene(project, tmp_path, capsys):
    out = tmp_path / "view.png"
    assert main(["view", str(project.root), "--port", "0", "--screenshot", str(out), "--size", "800x600"]) == 0
    assert f"screenshot: {out} (800x600)" in capsys.readouterr().out
    png = out.read_bytes()
    assert not is_blank(png)
    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    assert img.shape == (600, 800, 3)
    # the 3-D canvas (left of the GUI panel) holds many coloured pixels: the map points
    canvas = img[:, :450]
    saturation = canvas.max(-1) - canvas.min(-1)
    assert (saturation > 60).sum() > 2000


def test_viewer_service_reuses_the_running_server(tmp_path):
    from geoloc_studio.viewer.launch import ViewerService

    project = Project.load(write_project(tmp_path / "p", with_qa=False, n_points=2000))
    warned = []
    service = ViewerService(port=0, warn=warned.append)
    try:
        url, reused = service.show(project, "seg-a")
        first = service.viewer
        assert url.startswith("http://127.0.0.1:") and not reused
        url2, reused = service.show(project, "seg-b")
        assert (url2, reused) == (url, True) and service.viewer is first
        assert first.gui_segment.value == "seg-b" and first.state.focus == "seg-b"
        # a rebuilt pack (or an edited project file) makes a fresh viewer
        import os

        manifest = project.root / "maps" / "seg-a" / "manifest.json"
        os.utime(manifest, ns=(manifest.stat().st_atime_ns, manifest.stat().st_mtime_ns + 10**9))
        _, reused = service.show(project, "seg-a")
        assert not reused and service.viewer is not first
    finally:
        service.close()
    assert service.viewer is None


def test_a_project_without_packs_has_no_point_budget_to_set(tmp_path):
    project = Project.load(write_project(tmp_path / "p", with_pack=False, with_qa=False))
    v = Viewer(build_scene(project), project=project, port=0)
    try:
        assert v.scene.point_count == 0 and v.gui_budget.disabled
    finally:
        v.close()
