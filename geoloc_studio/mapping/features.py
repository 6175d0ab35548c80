"""SIFT by OpenCV in COLMAP's terms, shared by the map build and relocalisation.

OpenCV's SIFT finds the keypoints COLMAP's does (contrast threshold 0.02: COLMAP's peak
threshold 0.0067 x 3 octave layers) and its descriptors become the bytes COLMAP stores
(L1-root normalised, x512, uint8), so a map built from one matches queries of the other.
"""

from __future__ import annotations

import numpy as np

CONTRAST_THRESHOLD = 0.02  # cv2.SIFT's; its 0.04 default finds ~35 % fewer keypoints than COLMAP's


def opencv_sift(sift, grey: np.ndarray, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints (n, 2) in COLMAP's pixel convention and their descriptors (n, 128) as COLMAP
    stores them (L1-root normalised, x512, uint8), by the ``cv2.SIFT`` object ``sift`` on the
    greyscale image resized by ``scale`` (keypoints mapped back to full resolution)."""
    import cv2

    if scale != 1.0:
        grey = cv2.resize(grey, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    kp, desc = sift.detectAndCompute(grey, None)
    if desc is None:
        return np.zeros((0, 2)), np.zeros((0, 128), np.uint8)
    # OpenCV puts a pixel's centre at integer coordinates, COLMAP at +0.5 (pixel corners scale)
    xy = (np.array([k.pt for k in kp], np.float64).reshape(-1, 2) + 0.5) / scale
    d = desc.astype(np.float64)
    d /= np.maximum(d.sum(axis=1, keepdims=True), 1e-12)
    return xy, np.minimum(np.round(512.0 * np.sqrt(d)), 255).astype(np.uint8)
