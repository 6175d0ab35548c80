"""The "inspect in the 3D viewer" key of the Segments and Jobs tabs (and its palette command).

The first press starts the browser viewer (``geoloc_studio.viewer``: viser, imported only then)
in a worker and logs its URL; later presses reuse the running server and fly its open browser
views to the segment. The server lives on the app (``GeolocApp.viewer_service``), so both tabs
share it, and stops with the app.
"""

from __future__ import annotations

from textual import work

from geoloc_studio.app.actions import Action

VIEW_ACTION = Action("i", "view_in_browser", "Inspect the selected segment in the 3D viewer (browser)", "Segments",
                     False)


class ViewerKey:
    """Mixin for a pane: ``action_view_in_browser`` asks :meth:`viewer_segment` which segment to show."""

    WORKER_LABELS = {"viewer": "3D viewer"}

    def viewer_segment(self) -> str | None:
        raise NotImplementedError

    def action_view_in_browser(self) -> None:
        s = self.session
        if s.project is None:
            self.notify("open a project first", severity="warning")
            return
        app = self.studio
        if app.viewer_service is None:
            from geoloc_studio.viewer.launch import ViewerService

            # warnings (a corrupt pack...) go to the app's log, not to the terminal Textual draws on
            app.viewer_service = ViewerService(warn=lambda m: app.call_from_thread(self.report, "warning", m))
        segment = self.viewer_segment()
        self.report("info", f"3D viewer: {'starting' if app.viewer_service.viewer is None else 'showing'} "
                            f"{segment or 'the project'} ...", notify=False)
        self._start_viewer(app.viewer_service, s.project, segment)

    @work(thread=True, name="viewer", exit_on_error=False, group="viewer")
    def _start_viewer(self, service, project, segment: str | None) -> tuple[str, bool, str | None]:
        url, reused = service.show(project, segment)
        return url, reused, segment

    def viewer_done(self, result: tuple[str, bool, str | None]) -> None:
        url, reused, segment = result
        where = f"{segment} " if segment else ""
        how = "the running viewer, flown to it" if reused else "a new viewer"
        self.report("done", f"3D viewer: {where}at {url} ({how}; open it in a browser)")
