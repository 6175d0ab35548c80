"""Quick-look PNGs of a sample's DSM with its route: hillshade tinted by height, route on top."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio

from geoloc_studio.fsutil import atomic_write_bytes


def hillshade(z_m: np.ndarray, cell_m: float, azimuth_deg: float = 315.0, altitude_deg: float = 45.0) -> np.ndarray:
    """Lambertian shade in 0..1 of a north-up grid (row 0 = north), sun from ``azimuth_deg``."""
    dz_dy, dz_dx = np.gradient(z_m, cell_m)
    dz_dy = -dz_dy  # rows run south
    az, alt = np.radians(azimuth_deg), np.radians(altitude_deg)
    sun = np.array([np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)])
    n = np.stack([-dz_dx, -dz_dy, np.ones_like(z_m)])
    n /= np.linalg.norm(n, axis=0)
    return np.clip(np.tensordot(sun, n, axes=1), 0.0, 1.0)


def render_png(
    dsm_path: str | Path,
    out_png: str | Path,
    route_xy_m: np.ndarray | None = None,
    dtm_path: str | Path | None = None,
    max_px: int = 1100,
    marks: list[tuple[float, float, str]] | None = None,
    window: tuple[float, float, float, float] | None = None,
) -> Path:
    """Write a PNG of the DSM (hillshade, tinted by height above ``dtm_path`` or above the DSM's
    low ground) with the
    route in red and labelled ``marks`` (x_m, y_m, text); ``window`` = (west, south, east, north)."""
    import cv2

    with rasterio.open(dsm_path) as src:
        if window is not None:
            win = rasterio.windows.from_bounds(*window, transform=src.transform).round_offsets().round_lengths()
        else:
            win = rasterio.windows.Window(0, 0, src.width, src.height)
        z = src.read(1, window=win, masked=True).filled(np.nan).astype(np.float64)
        tr = src.window_transform(win)
    if dtm_path is not None:
        with rasterio.open(dtm_path) as src:
            ground = src.read(1, window=win, masked=True).filled(np.nan).astype(np.float64)
    cell = tr.a
    zf = np.where(np.isfinite(z), z, np.nanmin(z))
    shade = hillshade(zf, cell)
    tint_src = zf - np.nanpercentile(zf, 2) if dtm_path is None else np.nan_to_num(zf - ground)
    t = np.clip(tint_src / 60.0, 0, 1)
    # ground grey-green, high roofs warm: enough to read heights without a colour bar library
    base = np.stack([0.55 + 0.45 * t, 0.65 - 0.1 * t, 0.55 - 0.35 * t], axis=-1)
    rgb = base * (0.35 + 0.65 * shade[..., None])
    img = (np.clip(rgb, 0, 1) * 255).astype(np.uint8)[..., ::-1].copy()  # BGR for cv2
    scale = min(1.0, max_px / max(img.shape[:2]))
    if scale < 1.0:
        img = cv2.resize(img, (int(img.shape[1] * scale), int(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)

    def px(xy: np.ndarray) -> np.ndarray:
        inv = ~tr
        cols, rows = inv * (xy[:, 0], xy[:, 1])
        return np.round(np.stack([cols, rows], axis=1) * scale).astype(np.int32)

    if route_xy_m is not None:
        pts = px(np.asarray(route_xy_m, dtype=np.float64))
        cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, (0, 0, 230), 2, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[0]), 6, (0, 200, 0), -1)
        cv2.circle(img, tuple(int(v) for v in pts[-1]), 6, (200, 0, 0), -1)
    for x, y, text in marks or []:
        p = px(np.array([[x, y]]))[0]
        cv2.putText(img, text, (int(p[0]) + 6, int(p[1]) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(img, text, (int(p[0]) + 6, int(p[1]) - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    img = (img // 16) * 16 + 8  # 16 levels a channel: the PNG shrinks ~3x and still reads well
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise RuntimeError(f"{out_png}: PNG encoding failed")
    atomic_write_bytes(out_png, buf.tobytes())
    return Path(out_png)
