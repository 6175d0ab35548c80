"""Open a project in the viewer: forecast (for the sky), scene, server; and headless screenshots."""

from __future__ import annotations

import sys
from pathlib import Path

from geoloc_studio.errors import GeolocError


def warn_stderr(message: str) -> None:
    print(f"warning: {message}", file=sys.stderr, flush=True)


def project_forecast(project, warn=warn_stderr):
    """The project's forecast (from the cache, else computed and cached); None with a warning when
    it cannot be made (no DSM, no element sets...): the viewer then shows no sky rays."""
    from geoloc_studio.forecast.pipeline import run_forecast

    try:
        return run_forecast(project)
    except GeolocError as exc:
        warn(f"no sky rays and no GNSS modes along the route: the forecast failed: {exc}")
        return None


def open_viewer(project, segment_ids=None, host: str = "127.0.0.1", port: int = 8080, warn=warn_stderr, state=None):
    """Build the scene of ``project`` and serve it with ``state`` (a ViewState: colour, budget, layers);
    return the running :class:`Viewer`."""
    from geoloc_studio.viewer.scene import build_scene
    from geoloc_studio.viewer.server import Viewer, ViewState

    early: list[str] = []

    def both(message: str) -> None:
        early.append(message)
        warn(message)

    forecast = project_forecast(project, both)
    if forecast is not None and state is not None and state.sky_epoch_utc:
        from geoloc_studio.viewer.sky import epoch_index

        epoch_index(forecast, state.sky_epoch_utc)  # an epoch outside the window is said before anything is served
    scene = build_scene(project, segment_ids, forecast=forecast, warn=warn)
    scene.warnings[:0] = early  # the GUI lists them too
    return Viewer(scene, project=project, forecast=forecast, host=host, port=port, state=state or ViewState())


def screenshot(viewer, out: str | Path, size: tuple[int, int] = (1600, 1000), timeout_s: float = 180.0,
               warn=warn_stderr) -> Path:
    """Load the viewer in headless Chromium, wait until the scene is drawn, write a PNG to ``out``.

    When software WebGL is too slow to give the page a frame within ``timeout_s`` (a large DSM
    surface on a busy machine), the browser's own render of the 3-D view (without the GUI panel)
    is written instead, with a warning.
    """
    import io

    from PIL import Image

    from geoloc_studio.fsutil import atomic_write_bytes
    from geoloc_studio.viewer.browser import Browser, is_blank

    out = Path(out)
    with Browser(size) as browser:
        browser.open(viewer.url, timeout_s=timeout_s)
        viewer.wait_drawn(timeout_s=timeout_s)
        # viser's toast about software WebGL is true of every headless machine and says nothing about the map
        browser.page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
        browser.page.wait_for_timeout(500)  # the GUI panel's last layout pass
        try:
            png = browser.screenshot(timeout_s)
        except Exception as exc:  # noqa: BLE001 - playwright's TimeoutError; any failure falls back the same way
            warn(f"the page gave no frame within {timeout_s:.0f} s ({type(exc).__name__}); writing the 3-D view "
                 f"without the GUI panel")
            buf = io.BytesIO()
            Image.fromarray(viewer.wait_drawn(timeout_s=timeout_s, size=size)).save(buf, format="PNG")
            png = buf.getvalue()
    if is_blank(png):
        raise GeolocError(f"{out}: the page at {viewer.url} drew nothing (blank screenshot); not written")
    atomic_write_bytes(out, png)
    return out

class ViewerService:
    """At most one running viewer for a shell (the app): a second request reuses it.

    ``show`` starts the viewer of a project on first use (port 8080, or a free one when that is
    taken) and afterwards only flies the open browser views to the asked segment. A request for
    another project, or after the project's file or a map pack changed, starts a fresh viewer.
    Thread-safe: the app calls it from a worker thread.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, warn=warn_stderr):
        import threading

        self.host, self.port, self.warn = host, port, warn
        self._lock = threading.Lock()
        self.viewer = None
        self._key = None

    @staticmethod
    def _fingerprint(project) -> tuple:
        """What a viewer was built from: the project file, every pack manifest and saved run (by mtime)
        and the segments as they stand in memory (the app's unsaved edits count)."""
        root = project.root
        files = [project.file, *sorted(root.glob("maps/*/manifest.json")), *sorted(root.glob("qa/relocalise/*.json"))]
        segments = tuple((s.id, s.start_m, s.end_m, s.mode) for s in project.model.segments)
        return str(root), tuple((str(p), p.stat().st_mtime_ns) for p in files if p.exists()), segments

    def show(self, project, segment_id: str | None = None) -> tuple[str, bool]:
        """(URL, reused) of a viewer showing ``project``, its browsers flown to ``segment_id``."""
        from geoloc_studio.viewer.server import PortBusyError

        with self._lock:
            key = self._fingerprint(project)
            reused = self.viewer is not None and key == self._key
            if not reused:
                self.close_locked()
                try:
                    self.viewer = open_viewer(project, None, self.host, self.port, warn=self.warn)
                except PortBusyError:
                    self.viewer = open_viewer(project, None, self.host, 0, warn=self.warn)
                self._key = key
            if segment_id is not None and segment_id in self.viewer.scene.focus:
                self.viewer.fly_to(segment_id)
            return self.viewer.url, reused

    def close_locked(self) -> None:
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
            self._key = None

    def close(self) -> None:
        with self._lock:
            self.close_locked()
