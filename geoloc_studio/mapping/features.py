"""SIFT by OpenCV in COLMAP's terms, shared by the map build and relocalisation.

OpenCV's SIFT finds the keypoints COLMAP's does (contrast threshold 0.02: COLMAP's peak
threshold 0.0067 x 3 octave layers) and its descriptors become the bytes COLMAP stores
(L1-root normalised, x512, uint8), so a map built from one matches queries of the other.
"""

from __future__ import annotations

import numpy as np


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


_COLMAP_EXTRACTORS: dict[tuple, object] = {}  # this process's COLMAP SIFT, made once per setting


def colmap_extraction_options(num_threads: int, max_num_features: int, first_octave: int,
                              detector: dict | None = None):
    """pycolmap's FeatureExtractionOptions on the CPU with these SIFT settings (``detector``: more
    SiftExtractionOptions fields, e.g. ``peak_threshold``): the one set-up of both the one-call
    extractor and the per-image one, so that they find the same keypoints."""
    import pycolmap

    opts = pycolmap.FeatureExtractionOptions(num_threads=num_threads, use_gpu=False)
    opts.sift.max_num_features = max_num_features
    opts.sift.first_octave = first_octave
    for field, value in (detector or {}).items():
        setattr(opts.sift, field, value)
    return opts


def colmap_sift_file(path: str, max_num_features: int, first_octave: int,
                     detector: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """COLMAP's CPU SIFT (one thread) of the image at ``path`` in grey (``detector``: more
    SiftExtractionOptions fields, e.g. ``peak_threshold``): keypoints (n, 2) and
    descriptors (n, 128, uint8); each worker process of ``sift_shard`` runs it (pycolmap holds
    the GIL while it extracts: two threads took as long as one, docs/mapping.md, session 7)."""
    import cv2
    import pycolmap

    key = (max_num_features, first_octave, tuple(sorted((detector or {}).items())))
    if key not in _COLMAP_EXTRACTORS:
        opts = colmap_extraction_options(1, max_num_features, first_octave, detector)
        _COLMAP_EXTRACTORS[key] = pycolmap.FeatureExtractor.create(opts, pycolmap.Device.cpu)
    kp, desc = _COLMAP_EXTRACTORS[key].extract_from_uint8_array(cv2.imread(path, cv2.IMREAD_GRAYSCALE))
    return np.array([(k.x, k.y) for k in kp], np.float64).reshape(-1, 2), np.asarray(desc.data, np.uint8)
