"""The viser server: draws a :class:`~geoloc_studio.viewer.scene.Scene` and its GUI panel.

A thin layer: every number and array comes from the plain-Python scene modules; this module
only turns them into viser nodes and GUI controls. viser is imported when a ``Viewer`` is made.
"""

from __future__ import annotations

import contextlib
import errno
import io
import socket
import threading
from dataclasses import dataclass

import numpy as np

from geoloc_studio.errors import GeolocError
from geoloc_studio.viewer import colours
from geoloc_studio.viewer.lod import allocate, chunks, tile_distances_m
from geoloc_studio.viewer.scene import Scene
from geoloc_studio.viewer.sky import epoch_index

DEFAULT_POINT_BUDGET = 2_000_000
MAX_FRUSTUMS = 300  # more keyframes than this: every n-th is drawn (the rest add clutter, not information)


class PortBusyError(GeolocError):
    """The requested port is taken."""


def free_port(host: str, port: int) -> int:
    """``port`` if it can be bound on ``host`` (a free one when ``port`` is 0); PortBusyError otherwise.

    viser itself would silently move to the next port, and the printed URL would then lie.
    """
    try:
        # the address family follows the host: "::1" or "::" are IPv6, and an AF_INET socket cannot bind them
        family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except socket.gaierror as exc:
        raise GeolocError(f"cannot listen on {host}:{port} ({exc.strerror})") from None
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(address)
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise PortBusyError(f"port {port} on {host} is already in use: pick another with --port N, "
                                    f"or --port 0 for a free one") from None
            raise GeolocError(f"cannot listen on {host}:{port} ({exc.strerror})") from None
        return int(s.getsockname()[1])


@dataclass
class ViewState:
    colour_by: str = "rgb"
    point_size_m: float = 0.15
    point_budget: int = DEFAULT_POINT_BUDGET
    focus: str | None = None  # segment id the LOD is centred on
    sky: bool | None = None  # sky rays shown; None: only when there are no map points to look at
    sky_chainage_m: float | None = None  # None: the middle of the focus segment
    sky_epoch_utc: str | None = None  # None: the forecast's first epoch
    surface: bool = False  # the DSM surface (read on first use)


class Viewer:
    """A running viser server showing ``scene``. ``forecast`` (or None) gives the sky rays;
    ``project`` (or None) is read for the DSM surface when it is switched on."""

    def __init__(self, scene: Scene, project=None, forecast=None, host: str = "127.0.0.1", port: int = 8080,
                 state: ViewState | None = None):
        import viser

        self.scene = scene
        self.project = project
        self.forecast = forecast
        self.state = state or ViewState()
        if self.state.focus is None and scene.segment_ids:
            self.state.focus = next((s for s in scene.segment_ids if s in scene.focus), None)
        self.host = host
        self.port = free_port(host, port)
        self._lock = threading.RLock()
        self._point_handles: list = []
        self._surface_handles: list = []
        self._surface = None
        self._sky_handles: list = []
        self.drawn_points = 0
        self.max_message_bytes = 0
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints its own banner; the caller prints the URL
            self.server = viser.ViserServer(host=host, port=self.port, verbose=False)
        self.port = int(self.server.get_port())
        self.server.gui.configure_theme(control_width="medium", dark_mode=False, show_logo=False)
        self.server.scene.set_up_direction("+z")
        self._build_gui()
        with self.server.atomic():
            self._draw_route()
            self._draw_keyframes()
            self._draw_qa()
            self._draw_points()
            self._draw_sky()
        self._draw_surface()
        self._set_initial_camera()

    # -------------------------------------------------------------- life cycle
    @property
    def url(self) -> str:
        host = {"0.0.0.0": "127.0.0.1", "": "127.0.0.1", "::": "::1"}.get(self.host, self.host)
        return f"http://[{host}]:{self.port}/" if ":" in host else f"http://{host}:{self.port}/"

    def close(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()

    def wait_drawn(self, timeout_s: float = 120.0, size: tuple[int, int] = (400, 300)) -> np.ndarray:
        """Block until a browser is connected and has drawn the scene; return that client's render.

        The render request travels behind every scene message on the same websocket, so its
        answer means the browser has decoded and drawn all of them.
        """
        import time

        deadline = time.monotonic() + timeout_s
        while not self.server.get_clients():
            if time.monotonic() > deadline:
                raise GeolocError(f"no browser connected to {self.url} within {timeout_s:.0f} s")
            time.sleep(0.05)
        client = next(iter(self.server.get_clients().values()))
        client.flush()
        return client.get_render(height=size[1], width=size[0], transport_format="png")

    # -------------------------------------------------------------- GUI
    def _build_gui(self) -> None:
        gui, sc = self.server.gui, self.scene
        o = sc.origin_m
        gui.add_markdown(f"**{sc.name}** · {sc.crs} · origin {o[0]:.0f}, {o[1]:.0f}, {o[2]:.0f} m")
        with gui.add_folder("Segments"):
            options = sc.segment_ids or ["(none)"]
            self.gui_segment = gui.add_dropdown("Segment", options=options,
                                                initial_value=self.state.focus or options[0])
            self.gui_fly = gui.add_button("Fly to segment")
        with gui.add_folder("Layers"):
            self.gui_points = gui.add_checkbox("Map points", True)
            self.gui_frustums = gui.add_checkbox("Keyframes", True)
            self.gui_qa = gui.add_checkbox("QA poses", True)
            self.gui_route = gui.add_checkbox("Route by mode", True)
            self.gui_surface = gui.add_checkbox("DSM surface", self.state.surface and self.project is not None,
                                                disabled=self.project is None)
            self.gui_buildings = gui.add_checkbox("Buildings", True, disabled=self.project is None)
            sky_on = self.state.sky if self.state.sky is not None else sc.point_count == 0
            self.gui_sky = gui.add_checkbox("Sky rays", bool(sky_on and self.forecast is not None),
                                            disabled=self.forecast is None)
        with gui.add_folder("Points"):
            self.gui_colour = gui.add_dropdown("Colour by", options=colours.COLOUR_BY, initial_value=self.state.colour_by)
            self.gui_size = gui.add_slider("Point size (m)", min=0.01, max=0.5, step=0.01, initial_value=self.state.point_size_m)
            total = max(sc.point_count, 1)
            lo = min(1_000, total)
            # With no map points (no pack built yet) there is nothing to budget: the slider showed "1".
            self.gui_budget = gui.add_slider("Point budget", min=lo, max=total, step=1_000 if total > lo else 1,
                                             initial_value=int(np.clip(self.state.point_budget, lo, total)),
                                             disabled=sc.point_count == 0)
            self.gui_counts = gui.add_markdown("")
        with gui.add_folder("Sky"):
            if self.forecast is not None:
                f = self.forecast
                start = self._default_chainage()
                self.gui_chainage = gui.add_slider("Chainage (m)", min=round(float(f.chainage_m[0]), 1),
                                                   max=round(float(f.chainage_m[-1]), 1),
                                                   step=float(max(np.median(np.diff(f.chainage_m)), 0.1)) if f.n_samples > 1 else 1.0,
                                                   initial_value=float(np.clip(start, round(float(f.chainage_m[0]), 1),
                                                                               round(float(f.chainage_m[-1]), 1))))
                self.gui_epoch = gui.add_slider("Epoch", min=0, max=max(f.n_epochs - 1, 1), step=1,
                                                initial_value=epoch_index(f, self.state.sky_epoch_utc)
                                                if self.state.sky_epoch_utc else 0,
                                                disabled=f.n_epochs < 2)
            self.gui_sky_text = gui.add_markdown("" if self.forecast is not None else "no forecast: no sky rays")
        self.gui_pick = gui.add_markdown("")
        if sc.warnings or sc.notes:
            with gui.add_folder("Warnings" if sc.warnings else "Notes"):
                gui.add_markdown("\n".join(f"- {w}" for w in [*sc.warnings, *sc.notes]))

        self.gui_fly.on_click(lambda _: self.fly_to(self.gui_segment.value))
        self.gui_points.on_update(lambda _: self._set_visible(self._point_handles, self.gui_points.value))
        self.gui_frustums.on_update(lambda _: self._set_visible(self._frustum_handles, self.gui_frustums.value))
        self.gui_qa.on_update(lambda _: self._set_visible(self._qa_handles, self.gui_qa.value))
        self.gui_route.on_update(lambda _: self._set_visible(self._route_handles, self.gui_route.value))
        self.gui_surface.on_update(lambda _: self._draw_surface())
        self.gui_buildings.on_update(lambda _: self._draw_surface())
        self.gui_sky.on_update(lambda _: self._draw_sky())
        self.gui_colour.on_update(lambda _: self._redraw_points())
        self.gui_budget.on_update(lambda _: self._redraw_points())
        self.gui_size.on_update(lambda _: self._resize_points())
        if self.forecast is not None:
            self.gui_chainage.on_update(lambda _: self._draw_sky())
            self.gui_epoch.on_update(lambda _: self._draw_sky())

    def _default_chainage(self) -> float:
        f = self.forecast
        if self.state.sky_chainage_m is not None:
            return float(f.chainage_m[f.sample_at(self.state.sky_chainage_m)])
        seg = next((s for s in (self.scene.route.segments if self.scene.route else []) if s["id"] == self.state.focus), None)
        f = self.forecast
        c = (seg["start_m"] + seg["end_m"]) / 2 if seg else float(f.chainage_m[len(f.chainage_m) // 2])
        return float(f.chainage_m[f.sample_at(c)])

    @staticmethod
    def _set_visible(handles: list, visible: bool) -> None:
        for h in handles:
            h.visible = visible

    # -------------------------------------------------------------- camera
    def _view_of(self, segment_id: str | None) -> tuple[np.ndarray, np.ndarray]:
        target = self.scene.focus.get(segment_id) if segment_id else None
        if target is None:
            pts = [t.points[:200] for t in self.scene.tiles] or ([self.scene.route.points] if self.scene.route else [])
            target = np.median(np.concatenate(pts), axis=0) if pts else np.zeros(3, np.float32)
        target = np.asarray(target, np.float64)
        seg = next((s for s in (self.scene.route.segments if self.scene.route else []) if s["id"] == segment_id), None)
        if seg is None:
            return target + np.array([-45.0, -55.0, 40.0]), target
        # From behind and to the left of the direction of travel, above the roofs, far enough to see
        # the segment whole (up to 150 m away: a long segment is flown along, not framed).
        dist = float(np.clip(0.8 * (seg["end_m"] - seg["start_m"]), 30.0, 150.0))
        fwd = np.array([*seg["direction_xy"], 0.0])
        left = np.array([-fwd[1], fwd[0], 0.0])
        return target + dist * (-0.55 * fwd + 0.6 * left + np.array([0, 0, 0.55])), target

    def _set_initial_camera(self) -> None:
        position, look_at = self._view_of(self.state.focus)
        if self.forecast is not None and self.gui_sky.value and (self.state.sky_chainage_m is not None or not self.scene.tiles):
            look_at = self.sky().antenna.astype(np.float64)
            # steep enough to see the antenna down a street canyon
            position = look_at + np.array([-25.0, -30.0, 70.0])
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = position, look_at, (0.0, 0.0, 1.0)
        cam.far = 5000.0

    def fly_to(self, segment_id: str) -> None:
        """Move every open browser's camera to ``segment_id`` and centre the level of detail there."""
        if self.gui_segment.value != segment_id and segment_id in self.scene.segment_ids:
            self.gui_segment.value = segment_id
        position, look_at = self._view_of(segment_id)
        with self._lock:
            self.state.focus = segment_id if segment_id in self.scene.focus else self.state.focus
            self.state.sky_chainage_m = None
        for client in self.server.get_clients().values():
            with client.atomic():
                client.camera.position = position
                client.camera.look_at = look_at
        self._redraw_points()  # the level of detail follows the focus
        if self.forecast is not None:
            self.gui_chainage.value = self._default_chainage()

    # -------------------------------------------------------------- points
    def point_colours(self, tile, n: int) -> np.ndarray:
        mode = self.gui_colour.value
        if mode == "tile":
            return np.broadcast_to(np.array(colours.tile_colour(tile.index), np.uint8), (n, 3))
        if mode == "observations":
            return colours.colour_map(np.log2(np.maximum(tile.observations[:n], 1).astype(np.float64)), np.log2(3), np.log2(40))
        if mode == "height":
            lo, hi = self._height_range
            return colours.colour_map(tile.points[:n, 2], lo, hi)
        return tile.rgb[:n]

    def _draw_points(self) -> None:
        sc = self.scene
        tiles = sc.tiles
        if tiles:
            z = np.concatenate([t.points[:2000, 2] for t in tiles])
            self._height_range = (float(np.percentile(z, 2)), float(np.percentile(z, 98)))
        focus = sc.focus.get(self.state.focus) if self.state.focus else None
        centres = np.array([t.centre_xy_m - sc.origin_m[:2] for t in tiles]).reshape(-1, 2)
        dist = tile_distances_m(centres, None if focus is None else np.asarray(focus)[:2])
        take = allocate(np.array([len(t) for t in tiles]), dist, int(self.gui_budget.value))
        handles, drawn = [], 0
        for i in np.argsort(dist, kind="stable"):  # nearest tiles travel first
            t, n = tiles[i], int(take[i])
            if n == 0:
                continue
            rgb = self.point_colours(t, n)
            for k, sl in enumerate(chunks(n)):
                handles.append(self.server.scene.add_point_cloud(
                    f"/maps/{t.segment_id}/{t.name}/{k}", t.points[sl], np.ascontiguousarray(rgb[sl]),
                    point_size=float(self.gui_size.value), point_shape="rounded", precision="float32",
                    visible=self.gui_points.value))
                self.max_message_bytes = max(self.max_message_bytes, (sl.stop - sl.start) * 15)
            drawn += n
        self._point_handles, self.drawn_points = handles, drawn
        packs = len([p for p in sc.packs if p.tiles])
        self.gui_counts.content = (f"{drawn:,} of {sc.point_count:,} points drawn · {len(tiles)} tiles · {packs} "
                                   f"pack{'s' if packs != 1 else ''} · "
                                   f"{sum(len(p.keyframes.names) for p in sc.packs if p.keyframes):,} keyframes")

    def _redraw_points(self) -> None:
        with self._lock, self.server.atomic():
            for h in self._point_handles:
                h.remove()
            self._draw_points()

    def _resize_points(self) -> None:
        for h in self._point_handles:
            h.point_size = float(self.gui_size.value)

    # -------------------------------------------------------------- keyframes, QA, route
    def _draw_keyframes(self) -> None:
        self._frustum_handles = []
        for pack in self.scene.packs:
            kf = pack.keyframes
            if kf is None or not len(kf.names):
                continue
            step = max(1, -(-len(kf.names) // MAX_FRUSTUMS))
            for i in range(0, len(kf.names), step):
                h = self.server.scene.add_camera_frustum(
                    f"/keyframes/{pack.segment_id}/{i}", fov=kf.fov_rad, aspect=kf.aspect, scale=0.8, line_width=1.5,
                    color=colours.KEYFRAME_RGB, wxyz=kf.wxyz[i], position=kf.positions[i])
                h.on_click(lambda _e, kf=kf, i=i: self._show_keyframe(kf, i))
                self._frustum_handles.append(h)

    def _show_keyframe(self, kf, i: int) -> None:
        self.gui_pick.content = (f"keyframe **{kf.names[i]}** of {kf.segment_id} · chainage {kf.chainage_m[i]:.1f} m · "
                                 f"stamp {kf.stamps_s[i]:.3f} s")

    def _draw_qa(self) -> None:
        self._qa_handles = []
        scene = self.server.scene
        for q in self.scene.qa:
            base = f"/qa/{q.segment_id}/{q.drive}"
            ok = q.success & np.isfinite(q.positions).all(axis=1)
            if ok.any():
                self._qa_handles.append(scene.add_point_cloud(
                    f"{base}/ok", q.positions[ok], colours.error_colours(q.error_m[ok]), point_size=0.45,
                    point_shape="circle", precision="float32"))
            failed = ~q.success & np.isfinite(q.positions).all(axis=1)
            if failed.any():
                self._qa_handles.append(scene.add_point_cloud(
                    f"{base}/failed", q.positions[failed], colours.FAILED_RGB, point_size=0.7, point_shape="diamond",
                    precision="float32"))
            err = ok & np.isfinite(q.reference).all(axis=1)
            if err.any():
                seg = np.stack([q.positions[err], q.reference[err]], 1)
                self._qa_handles.append(scene.add_line_segments(f"{base}/error", seg, (250, 204, 21), line_width=2.0))

    def _draw_route(self) -> None:
        self._route_handles = []
        r = self.scene.route
        if r is None or len(r.points) < 2:
            return
        seg = np.stack([r.points[:-1], r.points[1:]], 1)
        rgb = np.array([colours.MODE_RGB[int(m)] for m in r.mode[:-1]], np.uint8)
        self._route_handles.append(self.server.scene.add_line_segments(
            "/route/line", seg, np.repeat(rgb[:, None, :], 2, axis=1), line_width=4.0))
        for s in r.segments:
            self._route_handles.append(self.server.scene.add_label(
                f"/route/labels/{s['id']}", f"{s['id']} ({s['mode']}, {s['end_m'] - s['start_m']:.0f} m)",
                position=s["label_xyz"]))

    # -------------------------------------------------------------- DSM surface
    def _draw_surface(self) -> None:
        with self._lock:
            for h in self._surface_handles:
                h.remove()
            self._surface_handles = []
            if not self.gui_surface.value:
                return
            if self._surface is None:
                try:
                    self._surface = self._make_surface()
                except GeolocError as exc:
                    self.gui_surface.value = False
                    self.gui_pick.content = f"DSM surface unavailable: {exc}"
                    return
            m = self._surface
            if self.gui_buildings.value:
                parts = [("ground", m.vertices, m.faces[~m.building], colours.GROUND_RGB),
                         ("buildings", m.vertices, m.faces[m.building], colours.BUILDING_RGB)]
            else:
                parts = [("ground", m.bare_vertices, m.faces, colours.GROUND_RGB)]
            for name, v, f, rgb in parts:
                if len(f):
                    self._surface_handles.append(self.server.scene.add_mesh_simple(
                        f"/surface/{name}", v, f, color=rgb, flat_shading=True, side="double", cast_shadow=False,
                        receive_shadow=False))

    def _make_surface(self):
        from geoloc_studio.viewer.surface import surface_mesh, window_for

        sc = self.scene
        if sc.route is None:
            raise GeolocError("no route to put the surface around")
        inside = np.zeros(len(sc.route.chainage_m), bool)
        for s in sc.route.segments:
            if s["id"] in sc.segment_ids:
                inside |= (sc.route.chainage_m >= s["start_m"]) & (sc.route.chainage_m <= s["end_m"])
        if not inside.any():
            inside[:] = True
        xy = sc.route.points[inside, :2].astype(np.float64) + sc.origin_m[:2]
        return surface_mesh(self.project, window_for(xy), sc.origin_m)

    # -------------------------------------------------------------- sky
    def sky(self):
        from geoloc_studio.viewer.sky import sky_rays

        return sky_rays(self.forecast, float(self.gui_chainage.value), int(self.gui_epoch.value), self.scene.origin_m)

    def _draw_sky(self) -> None:
        with self._lock:
            for h in self._sky_handles:
                h.remove()
            self._sky_handles = []
            if self.forecast is None or not self.gui_sky.value:
                return
            rays = self.sky()
            scene = self.server.scene
            if len(rays.ends):
                seg = np.stack([np.broadcast_to(rays.antenna, rays.ends.shape), rays.ends], 1)
                rgb = np.where(rays.usable[:, None], np.array(colours.USABLE_RGB), np.array(colours.BLOCKED_RGB))
                self._sky_handles.append(scene.add_line_segments(
                    "/sky/rays", seg, np.repeat(rgb[:, None, :].astype(np.uint8), 2, axis=1), line_width=2.5))
            ring = np.stack([rays.ring[:-1], rays.ring[1:]], 1)
            ring_rgb = np.where(rays.ring_unknown[:, None], np.array(colours.MODE_RGB[0]), np.array(colours.MASK_RGB))
            self._sky_handles.append(scene.add_line_segments(
                "/sky/mask", ring, np.repeat(ring_rgb[:, None, :].astype(np.uint8), 2, axis=1), line_width=3.0))
            when = str(rays.epoch_utc.astype("datetime64[m]")).replace("T", " ")
            self.gui_sky_text.content = (f"{when} UTC · chainage {rays.chainage_m:.0f} m · "
                                         f"**{int(rays.usable.sum())} usable**, {int(rays.blocked.sum())} blocked "
                                         f"above the {rays.cutoff_deg:g}° cut-off")
