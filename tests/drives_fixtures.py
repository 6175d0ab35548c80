"""Helpers for the drives tests: small real MCAP files written with the real writers."""

from __future__ import annotations

import numpy as np

T0_NS = 1_643_965_200_000_000_000  # 2022-02-04T09:00:00Z


def jpeg(seed: int, w: int = 64, h: int = 48) -> bytes:
    import cv2

    img = np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)
    _ok, buf = cv2.imencode(".jpg", img)
    return buf.tobytes()


def write_drive(path, encoding="ros2", n=30, stamps_ns=None, images=True, gnss=True, bad_images=(),
                chunk_size=2048, summary=True, zero_stamps=(), latlon=None, status=None):
    """A drive of ``n`` epochs at 10 Hz: image + camera info + fix per epoch (+ IMU for ros2)."""
    from geoloc_samples.render import pinhole_K
    from geoloc_studio.drives.write import DriveWriter

    stamps = stamps_ns if stamps_ns is not None else [T0_NS + k * 100_000_000 for k in range(n)]
    with DriveWriter(path, encoding, chunk_size=chunk_size, summary=summary) as w:
        for k, t in enumerate(stamps):
            st = 0 if k in zero_stamps else t
            if images:
                w.compressed_image(st, b"not a jpeg" if k in bad_images else jpeg(k), log_ns=t + 20_000_000)
                w.camera_info(st, pinhole_K(), 640, 480, log_ns=t + 20_000_000)
            if gnss:
                lat, lon = latlon[k] if latlon is not None else (51.5 + k * 1e-5, -0.1)
                s = status[k] if status is not None else 2
                w.navsat_fix(st, lat, lon, 40.0, s, [4e-4, 0, 0, 0, 4e-4, 0, 0, 0, 1e-3], log_ns=t + 5_000_000)
            if encoding == "ros2":
                w.imu(st, [0, 0, 0, 1], [0, 0, 0.01], [0.1, 0, 9.81], log_ns=t)
    return path
