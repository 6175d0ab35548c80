"""Map packs: a compact, checksummed, tiled visual point-cloud map of one segment.

The format is documented in ``docs/map-pack.md``. In short: ``manifest.json`` (schema version,
segment, CRS and local origin, source drive and its sha256, camera, build settings, counts,
bytes, checksums), ``tiles/<ix>_<iy>.pcd`` (binary PCD, float32 x y z relative to the origin,
rgb, observation count) with ``tiles/<ix>_<iy>.desc.npy`` (one uint8 PCA-compressed SIFT
descriptor per point), ``pointcloud_map_metadata.yaml`` (Autoware's tile index),
``descriptor_codec.npz`` (the learned projection) and ``keyframes.csv`` (poses and times).
"""

from __future__ import annotations

import contextlib
import csv
import datetime as dt
import hashlib
import io
import json
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio import __version__
from geoloc_studio.errors import InputError
from geoloc_studio.fsutil import atomic_write_bytes, current_umask, replace_folder
from geoloc_studio.mapping.frames import Camera

FORMAT = "geoloc-studio-map-pack"
SCHEMA_VERSION = 1
SIFT_SCALE = 512.0  # COLMAP stores unit-norm SIFT vectors as uint8 scaled by 512


class MapPackError(InputError):
    """A map pack is missing, corrupt, or from an unsupported schema version."""


@dataclass
class DescriptorCodec:
    """PCA projection of SIFT descriptors to ``dims`` values, quantised to one byte each.

    code = clip(round((pca(x) / step)), -127, 127) + 128 per dimension.
    """

    mean: np.ndarray  # (128,) float32
    components: np.ndarray  # (dims, 128) float32
    step: np.ndarray  # (dims,) float32

    @property
    def dims(self) -> int:
        return int(self.components.shape[0])

    @classmethod
    def fit(cls, descriptors: np.ndarray, dims: int, max_samples: int = 20000, seed: int = 0) -> DescriptorCodec:
        """Learn the projection from (n,128) SIFT descriptors (uint8 or float in COLMAP scale)."""
        x = np.asarray(descriptors, np.float32) / SIFT_SCALE
        if len(x) > max_samples:
            x = x[np.random.default_rng(seed).choice(len(x), max_samples, replace=False)]
        dims = min(dims, x.shape[1], max(len(x) - 1, 1))
        mean = x.mean(0)
        _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
        comp = vt[:dims].astype(np.float32)
        proj = (x - mean) @ comp.T
        # One step for all dimensions: per-dimension steps would whiten and distort distances.
        step = np.full(dims, max(np.percentile(np.abs(proj), 99.9) / 127.0, 1e-6), np.float32)
        return cls(mean.astype(np.float32), comp, step)

    def project(self, descriptors: np.ndarray) -> np.ndarray:
        """(n,128) SIFT -> (n,dims) float32 in the codec's units (step-scaled)."""
        x = np.asarray(descriptors, np.float32) / SIFT_SCALE
        return ((x - self.mean) @ self.components.T) / self.step

    def encode(self, descriptors: np.ndarray) -> np.ndarray:
        return (np.clip(np.rint(self.project(descriptors)), -127, 127) + 128).astype(np.uint8)

    @staticmethod
    def decode(codes: np.ndarray) -> np.ndarray:
        """uint8 codes -> float32 vectors comparable with ``project`` output."""
        return codes.astype(np.float32) - 128.0

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        np.savez(buf, mean=self.mean, components=self.components, step=self.step)
        return buf.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes) -> DescriptorCodec:
        z = np.load(io.BytesIO(data), allow_pickle=False)
        return cls(z["mean"], z["components"], z["step"])


@dataclass
class MapContent:
    """Everything a map pack holds, in absolute project-CRS coordinates."""

    segment: dict  # id, start_m, end_m, margin_m
    crs: str
    points_m: np.ndarray  # (n,3) float64
    colors: np.ndarray  # (n,3) uint8
    observations: np.ndarray  # (n,) track length
    descriptors: np.ndarray  # (n,dims) uint8 codes
    codec: DescriptorCodec
    keyframe_names: list[str]
    keyframe_stamps_s: np.ndarray
    keyframe_chainage_m: np.ndarray
    keyframe_centres_m: np.ndarray  # (k,3)
    keyframe_quat_xyzw: np.ndarray  # (k,4) world_from_cam
    camera: Camera
    source_drive: dict  # name, path, sha256
    build_settings: dict = field(default_factory=dict)
    georef: dict = field(default_factory=dict)
    tile_size_m: float = 20.0
    keyframe_sigma_m: np.ndarray | None = None  # (k, 3) 1-sigma along the route, across it, up
    keyframe_sfm_only: np.ndarray | None = None  # (k,) along-track position from SfM alone
    keyframe_along_backing: np.ndarray | None = None  # (k,) str: gnss | walls | odometry | sfm (georef.along_backing)


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pcd_bytes(xyz: np.ndarray, rgb: np.ndarray, observations: np.ndarray) -> bytes:
    """Binary PCD v0.7: float32 x y z, uint32 rgb (0x00RRGGBB), uint16 observations."""
    n = len(xyz)
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb observations\n"
        "SIZE 4 4 4 4 2\nTYPE F F F U U\nCOUNT 1 1 1 1 1\n"
        f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4"), ("obs", "<u2")])
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    c = rgb.astype(np.uint32)
    rec["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    rec["obs"] = np.minimum(observations, 65535)
    return header.encode("ascii") + rec.tobytes()


def read_pcd(data: bytes, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Parse a PCD written by ``pcd_bytes``: (xyz float32, rgb uint8, observations)."""
    marker = b"DATA binary\n"
    end = data.find(marker)
    if end < 0:
        raise MapPackError(f"{name}: not a binary PCD file")
    header = data[:end].decode("ascii", "replace")
    m = re.search(r"^POINTS (\d+)$", header, re.M)
    if not m or "FIELDS x y z rgb observations" not in header:
        raise MapPackError(f"{name}: unexpected PCD header")
    n = int(m.group(1))
    dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4"), ("obs", "<u2")])
    body = data[end + len(marker):]
    if len(body) != n * dtype.itemsize:
        raise MapPackError(f"{name}: PCD body holds {len(body)} bytes, header says {n} points")
    rec = np.frombuffer(body, dtype)
    xyz = np.stack([rec["x"], rec["y"], rec["z"]], 1)
    rgb = np.stack([(rec["rgb"] >> 16) & 255, (rec["rgb"] >> 8) & 255, rec["rgb"] & 255], 1).astype(np.uint8)
    return xyz, rgb, rec["obs"].astype(np.int64)


def _npy_bytes(a: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=False)
    return buf.getvalue()


def _software() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {"name": "geoloc-studio", "version": __version__}
    for dist in ("pycolmap", "open3d-cpu", "open3d", "numpy"):
        with contextlib.suppress(PackageNotFoundError):
            out[dist] = version(dist)
    return out


def _tile_uncertainty(content: MapContent, origin: np.ndarray, x_min: float, y_min: float, tile: float,
                      reach_m: float = 10.0) -> dict:
    """The largest 1-sigma along / across of the keyframes within ``reach_m`` of a tile's square
    (its points follow those keyframes), else of the nearest keyframe; and whether any of them
    rests on SfM alone along the route."""
    if content.keyframe_sigma_m is None or not len(content.keyframe_names):
        return {}
    c = content.keyframe_centres_m[:, :2] - origin[:2]
    dx = np.maximum.reduce([x_min - c[:, 0], np.zeros(len(c)), c[:, 0] - x_min - tile])
    dy = np.maximum.reduce([y_min - c[:, 1], np.zeros(len(c)), c[:, 1] - y_min - tile])
    d = np.hypot(dx, dy)
    sel = d <= reach_m
    if not sel.any():
        sel = d == d.min()
    sig = content.keyframe_sigma_m[sel]
    sfm = content.keyframe_sfm_only[sel] if content.keyframe_sfm_only is not None else np.zeros(int(sel.sum()), bool)

    def mx(v):
        v = v[np.isfinite(v)]
        return round(float(v.max()), 3) if len(v) else None
    out = {"sigma_along_m": mx(sig[:, 0]), "sigma_across_m": mx(sig[:, 1]), "sigma_up_m": mx(sig[:, 2]),
           "along_sfm_only": bool(sfm.any())}
    if content.keyframe_along_backing is not None:  # the weakest backing among its keyframes
        from geoloc_studio.mapping.georef import ALONG_BACKING

        have = set(content.keyframe_along_backing[sel].tolist())
        out["along_backed_by"] = max(have, key=ALONG_BACKING.index)
    return out


def write_map_pack(content: MapContent, dest: str | Path) -> dict:
    """Write ``content`` as a map pack folder at ``dest`` (replaced atomically); return the manifest."""
    dest = Path(dest)
    pts = np.asarray(content.points_m, float)
    if len(pts) == 0:
        raise InputError(f"{dest}: refusing to write a map pack without points")
    origin = np.array([math.floor(np.median(pts[:, 0])), math.floor(np.median(pts[:, 1])), math.floor(np.median(pts[:, 2]))])
    local = (pts - origin).astype(np.float32)
    tile = float(content.tile_size_m)
    ij = np.floor(local[:, :2] / tile).astype(np.int64)
    files: dict[str, bytes] = {}
    index = []
    meta_lines = [f"x_resolution: {tile:.1f}", f"y_resolution: {tile:.1f}"]
    keys, inverse = np.unique(ij, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    for t, (ix, iy) in enumerate(keys):
        sel = np.flatnonzero(inverse == t)
        name = f"{ix}_{iy}"
        pcd_rel, desc_rel = f"tiles/{name}.pcd", f"tiles/{name}.desc.npy"
        files[pcd_rel] = pcd_bytes(local[sel], content.colors[sel], content.observations[sel])
        files[desc_rel] = _npy_bytes(np.ascontiguousarray(content.descriptors[sel], np.uint8))
        x_min, y_min = float(ix * tile), float(iy * tile)
        entry = {"name": name, "pcd": pcd_rel, "descriptors": desc_rel, "x_min_m": x_min, "y_min_m": y_min,
                 "points": int(len(sel))}
        entry.update(_tile_uncertainty(content, origin, x_min, y_min, tile))
        index.append(entry)
        meta_lines.append(f"{name}.pcd: [{x_min:.1f}, {y_min:.1f}]")
    files["pointcloud_map_metadata.yaml"] = ("\n".join(meta_lines) + "\n").encode()
    files["descriptor_codec.npz"] = content.codec.to_bytes()
    kbuf = io.StringIO()
    w = csv.writer(kbuf, lineterminator="\n")
    k = len(content.keyframe_names)
    sig = content.keyframe_sigma_m if content.keyframe_sigma_m is not None else np.full((k, 3), np.nan)
    sfm_only = content.keyframe_sfm_only if content.keyframe_sfm_only is not None else np.zeros(k, bool)
    backing = (content.keyframe_along_backing if content.keyframe_along_backing is not None
               else np.where(sfm_only, "sfm", ""))
    w.writerow(["name", "stamp_s", "chainage_m", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw",
                "sigma_along_m", "sigma_across_m", "sigma_up_m", "along_sfm_only", "along_backed_by"])
    for i, n in enumerate(content.keyframe_names):
        c, q = content.keyframe_centres_m[i], content.keyframe_quat_xyzw[i]
        w.writerow([n, f"{content.keyframe_stamps_s[i]:.6f}", f"{content.keyframe_chainage_m[i]:.3f}",
                    *(f"{v:.4f}" for v in c), *(f"{v:.8f}" for v in q), *(f"{v:.3f}" for v in sig[i]),
                    int(bool(sfm_only[i])), str(backing[i])])
    files["keyframes.csv"] = kbuf.getvalue().encode()
    span_m = float(np.ptp(content.keyframe_chainage_m)) if len(content.keyframe_chainage_m) > 1 else 0.0
    by_kind = {
        "points": sum(len(v) for k, v in files.items() if k.endswith(".pcd")),
        "descriptors": sum(len(v) for k, v in files.items() if k.endswith(".desc.npy")),
        "keyframes": len(files["keyframes.csv"]),
        "index_and_codec": len(files["pointcloud_map_metadata.yaml"]) + len(files["descriptor_codec.npz"]),
    }
    total = sum(by_kind.values())
    seg_len_m = float(content.segment.get("end_m", 0.0)) - float(content.segment.get("start_m", 0.0))
    manifest = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "software": _software(),
        "created_utc": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "segment": content.segment,
        "crs": content.crs,
        "origin_m": origin.tolist(),
        "source_drive": content.source_drive,
        "camera": content.camera.to_dict(),
        "build_settings": content.build_settings,
        "georef": content.georef,
        "descriptor": {"type": "sift-pca-uint8", "dims": content.codec.dims, "codec": "descriptor_codec.npz"},
        "tiles": {"resolution_m": tile, "metadata": "pointcloud_map_metadata.yaml", "index": index},
        "counts": {"points": int(len(pts)), "keyframes": len(content.keyframe_names), "tiles": len(index)},
        "mapped_length_m": span_m,
        "bytes": {**by_kind, "total": total},
        "bytes_per_100m": total / span_m * 100.0 if span_m > 0 else None,  # of mapped length
        "bytes_per_100m_segment": total / seg_len_m * 100.0 if seg_len_m > 0 else None,
        "files": {k: {"sha256": _sha256(v), "bytes": len(v)} for k, v in sorted(files.items())},
    }
    files["manifest.json"] = json.dumps(manifest, indent=1).encode()
    _replaceable_pack(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes 0700; a pack folder is an ordinary folder
        for rel, data in files.items():
            atomic_write_bytes(tmp / rel, data)
        replace_folder(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return manifest


def _member(root: Path, rel: str) -> Path:
    """A file the manifest names, proved inside the pack: a manifest is input like any other, and
    ``../../etc/hostname`` or an absolute name must never be read."""
    from geoloc_studio.fsutil import inside

    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel or ".." in Path(rel).parts:
        raise MapPackError(f"{root / 'manifest.json'}: file name {str(rel)[:80]!r} leaves the map pack folder", root)
    try:
        return inside(root, rel)
    except InputError:
        raise MapPackError(f"{root / 'manifest.json'}: file {rel!r} leads outside the map pack (a symlink)", root) from None


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _check_manifest(root: Path, mpath: Path, m: dict) -> None:
    """Types and ranges of every manifest field the tool reads, each problem naming the key."""
    def bad(key: str, rule: str):
        raise MapPackError(f"{mpath}: manifest key '{key}' {rule}", mpath)

    files = m["files"]
    if not isinstance(files, dict) or not files:
        bad("files", "must be an object of file name -> {sha256, bytes}")
    for rel, info in files.items():
        _member(root, rel)
        if not (isinstance(info, dict) and isinstance(info.get("sha256"), str) and len(info["sha256"]) == 64
                and isinstance(info.get("bytes"), int) and not isinstance(info["bytes"], bool) and info["bytes"] >= 0):
            bad(f"files.{rel}", "must be {\"sha256\": 64 hex digits, \"bytes\": a whole number >= 0}")
    origin = m["origin_m"]
    if not (isinstance(origin, list) and len(origin) == 3 and all(_finite(v) for v in origin)):
        bad("origin_m", "must be a list of three finite numbers (metres)")
    if not isinstance(m["crs"], str):
        bad("crs", "must be a string such as 'EPSG:27700'")
    desc = m["descriptor"]
    if not (isinstance(desc, dict) and isinstance(desc.get("dims"), int) and 1 <= desc["dims"] <= 128
            and isinstance(desc.get("codec"), str)):
        bad("descriptor", "must be {\"dims\": 1..128, \"codec\": a file name}")
    if desc["codec"] not in files:
        bad("descriptor.codec", f"names {desc['codec']!r}, which 'files' does not list")
    cam = m["camera"]
    names = ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px")
    if not (isinstance(cam, dict) and all(_finite(cam.get(k)) and cam[k] > 0 for k in names)):
        bad("camera", f"must hold positive numbers {', '.join(names)}")
    tiles = m["tiles"]
    if not (isinstance(tiles, dict) and _finite(tiles.get("resolution_m")) and tiles["resolution_m"] > 0
            and isinstance(tiles.get("index"), list)):
        bad("tiles", "must be {\"resolution_m\": > 0, \"index\": a list of tiles}")
    for i, t in enumerate(tiles["index"]):
        if not (isinstance(t, dict) and isinstance(t.get("name"), str) and _finite(t.get("x_min_m"))
                and _finite(t.get("y_min_m")) and all(isinstance(t.get(k), str) and t[k] in files
                                                          for k in ("pcd", "descriptors"))):
            bad(f"tiles.index[{i}]", "must name a tile, its x_min_m/y_min_m and its pcd/descriptors files listed in 'files'")


def _replaceable_pack(dest: Path) -> None:
    """Refuse to move aside anything at ``dest`` that is not an earlier map pack: a user's folder
    of the same name, a file, or a symlink to somewhere else is never ours to delete."""
    if not (dest.exists() or dest.is_symlink()):
        return
    if dest.is_symlink() or not dest.is_dir():
        raise MapPackError(f"{dest}: exists and is not a map pack folder (a file or a symlink); move it away first", dest)
    try:
        manifest = json.loads((dest / "manifest.json").read_text())
        ours = isinstance(manifest, dict) and manifest.get("format") == FORMAT
    except (OSError, ValueError):
        ours = False
    if not ours:
        raise MapPackError(f"{dest}: exists and is not a geoloc-studio map pack (no valid manifest.json); "
                           "refusing to replace it: move it away first", dest)
@dataclass(frozen=True)
class PackManifest:
    """The numbers of a pack's ``manifest.json`` that build output, job records and the app read,
    typed (the whole manifest stays in ``raw``)."""

    segment_id: str
    points: int
    keyframes: int
    tiles: int
    bytes_total: int
    bytes_per_100m_mapped: float | None  # per 100 m of mapped length (the keyframes' span)
    bytes_per_100m_segment: float | None  # per 100 m of the segment itself
    mapped_length_m: float
    georef_rmse_m: float
    georef_inliers: int
    uncertainty: dict | None  # georef.uncertainty: sigma statistics, stretches along on SfM alone
    gnss_time_offset: dict | None
    raw: dict = field(repr=False, compare=False)

    @classmethod
    def from_dict(cls, m: dict) -> PackManifest:
        g = m.get("georef") or {}
        return cls(
            segment_id=str(m["segment"]["id"]), points=int(m["counts"]["points"]),
            keyframes=int(m["counts"]["keyframes"]), tiles=int(m["counts"]["tiles"]),
            bytes_total=int(m["bytes"]["total"]), bytes_per_100m_mapped=m.get("bytes_per_100m"),
            bytes_per_100m_segment=m.get("bytes_per_100m_segment"),
            mapped_length_m=float(m.get("mapped_length_m") or 0.0),
            georef_rmse_m=float(g.get("rmse_m", math.nan)), georef_inliers=int(g.get("inliers", 0)),
            uncertainty=g.get("uncertainty"), gnss_time_offset=g.get("gnss_time_offset"), raw=m)

    def stats(self) -> dict:
        """The numbers a project's ``map_builds`` row keeps."""
        out = {"points": self.points, "keyframes": self.keyframes, "bytes": self.bytes_total,
               "bytes_per_100m": round(self.bytes_per_100m_mapped or 0.0, 1),
               "georef_rmse_m": round(self.georef_rmse_m, 4)}
        if self.bytes_per_100m_segment is not None:
            out["bytes_per_100m_segment"] = round(self.bytes_per_100m_segment, 1)
        if self.uncertainty and self.uncertainty.get("sigma_along_m"):
            out["sigma_along_max_m"] = round(self.uncertainty["sigma_along_m"]["max"], 3)
            out["sigma_across_max_m"] = round(self.uncertainty["sigma_across_m"]["max"], 3)
        return out

    def describe(self) -> str:
        """One line for the user: size (per 100 m of segment and of mapped length) and fit."""
        seg = f"{self.bytes_per_100m_segment / 1e6:.3f} MB/100 m of segment, " if self.bytes_per_100m_segment else ""
        return (f"{self.points} points, {self.keyframes} keyframes, {self.tiles} tiles, {self.bytes_total / 1e6:.2f} MB "
                f"({seg}{(self.bytes_per_100m_mapped or 0) / 1e6:.3f} MB/100 m of mapped length "
                f"{self.mapped_length_m:.0f} m), residual to GNSS {self.georef_rmse_m:.3f} m RMSE over "
                f"{self.georef_inliers} fixes")

    def describe_uncertainty(self) -> list[str]:
        """Lines on the map's own accuracy: 1-sigma along / across, where along rests on SfM alone,
        and the receiver's time offset."""
        lines = []
        u = self.uncertainty
        if u and u.get("sigma_along_m"):
            a, c = u["sigma_along_m"], u["sigma_across_m"]
            lines.append(f"uncertainty (1 sigma, {u['method']}): along the route median {a['median']:.3f} m, "
                         f"max {a['max']:.3f} m; across median {c['median']:.3f} m, max {c['max']:.3f} m")
            stretches = u.get("along_sfm_only_m") or []
            backed = u.get("along_backed_by_m")
            if backed:
                what = {"gnss": "RTK-grade GNSS", "walls": "the DSM's walls", "odometry": "wheel odometry from an anchor",
                        "sfm": "SfM alone"}
                lines.append("along-track position backed by: " + "; ".join(
                    f"{what[b]} at " + ", ".join(f"{a:.0f}-{z:.0f} m" for a, z in v) for b, v in backed.items()))
            if stretches:
                lines.append("along-track position rests on SfM alone (no RTK-grade fix or DSM wall within 10 m"
                             + (", no wheel odometry" if backed is not None else "") + ") at "
                             + ", ".join(f"{a:.0f}-{b:.0f} m" for a, b in stretches))
        odo = ((self.raw.get("georef") or {}).get("refined") or {}).get("odometry")
        if odo:
            lines.append(f"wheel odometry ({odo.get('topic', '?')}): scale error {100 * odo['scale_error']:+.2f} % "
                         f"(+-{100 * odo['scale_error_sigma']:.2f}) estimated between the anchors, "
                         f"{odo['observations']} distances of {odo['window_m']:g} m, residual "
                         f"{odo['residual_rms_m']:.3f} m RMS")
        fba = ((self.raw.get("georef") or {}).get("refined") or {}).get("final_bundle_adjustment")
        if fba and fba.get("applied"):
            lines.append(f"final bundle adjustment with the refined keyframes as priors: points moved median "
                         f"{fba['point_shift_median_m']:.3f} m (p95 {fba['point_shift_p95_m']:.3f}), keyframes "
                         f"{fba['keyframe_shift_median_m']:.3f} m; reprojection {fba['reprojection_error_px_before']:.2f}"
                         f" -> {fba['reprojection_error_px_after']:.2f} px (median), {fba['elapsed_s']:.1f} s")
        o = self.gnss_time_offset
        if o and o.get("fixes"):
            if o.get("identifiable"):
                lines.append(f"GNSS time offset: best fit {o['offset_s']:+.3f} s (+-{o['sigma_s']:.3f}); residual "
                             f"{o['rmse_at_best_m']:.3f} m there vs {o['rmse_at_configured_m']:.3f} m as configured")
            else:
                lines.append("GNSS time offset: not identifiable from this drive (speed and heading too even)")
        return lines


@dataclass
class TileData:
    points_m: np.ndarray  # absolute, float64
    colors: np.ndarray
    observations: np.ndarray
    descriptors: np.ndarray  # uint8 codes


class MapPack:
    """A map pack on disk, verified against its manifest's checksums when opened."""

    def __init__(self, root: Path, manifest: dict, codec: DescriptorCodec):
        self.root = root
        self.manifest = manifest
        self.codec = codec
        self.origin_m = np.asarray(manifest["origin_m"], float)
        self.tile_size_m = float(manifest["tiles"]["resolution_m"])
        self._cache: dict[str, TileData] = {}

    @classmethod
    def open(cls, path: str | Path, verify: bool = True) -> MapPack:
        """Open the pack at ``path``; raise MapPackError naming the file when anything is off."""
        root = Path(path)
        mpath = root / "manifest.json"
        try:
            manifest = json.loads(mpath.read_text())
        except FileNotFoundError as exc:
            raise MapPackError(f"{mpath}: map pack manifest missing", mpath) from exc
        except (OSError, ValueError) as exc:
            raise MapPackError(f"{mpath}: map pack manifest unreadable ({exc})", mpath) from exc
        if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
            raise MapPackError(f"{mpath}: not a geoloc-studio map pack", mpath)
        version = manifest.get("schema_version")
        if not isinstance(version, int) or version > SCHEMA_VERSION or version < 1:
            raise MapPackError(
                f"{mpath}: map pack schema_version {version!r} is not supported (this geoloc-studio reads 1..{SCHEMA_VERSION})", mpath)
        for key in ("files", "tiles", "origin_m", "crs", "descriptor", "camera", "segment"):
            if key not in manifest:
                raise MapPackError(f"{mpath}: manifest lacks '{key}'", mpath)
        _check_manifest(root, mpath, manifest)
        if verify:
            cls._verify(root, manifest)
        codec = DescriptorCodec.from_bytes(cls._read(root, manifest, manifest["descriptor"]["codec"], verify=False))
        return cls(root, manifest, codec)

    @staticmethod
    def _verify(root: Path, manifest: dict) -> None:
        for rel, info in manifest["files"].items():
            path = _member(root, rel)
            try:
                data = path.read_bytes()
            except OSError as exc:
                raise MapPackError(f"{path}: map pack file missing or unreadable ({exc.strerror})", path) from exc
            if len(data) != info["bytes"] or _sha256(data) != info["sha256"]:
                raise MapPackError(
                    f"{path}: checksum mismatch (map pack corrupt: {len(data)} bytes, manifest says {info['bytes']})", path)

    @staticmethod
    def _read(root: Path, manifest: dict, rel: str, verify: bool = True) -> bytes:
        path = _member(root, rel)
        info = manifest["files"].get(rel)
        if info is None:
            raise MapPackError(f"{path}: not listed in the manifest", path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise MapPackError(f"{path}: map pack file missing or unreadable ({exc.strerror})", path) from exc
        if verify and _sha256(data) != info["sha256"]:
            raise MapPackError(f"{path}: checksum mismatch (map pack corrupt)", path)
        return data

    @property
    def info(self) -> PackManifest:
        return PackManifest.from_dict(self.manifest)

    @property
    def camera(self) -> Camera:
        return Camera.from_dict(self.manifest["camera"])

    @property
    def tiles(self) -> list[dict]:
        return self.manifest["tiles"]["index"]

    def tile(self, name: str) -> TileData:
        if name not in self._cache:
            entry = next((t for t in self.tiles if t["name"] == name), None)
            if entry is None:
                raise MapPackError(f"{self.root}: no tile {name}", self.root)
            xyz, rgb, obs = read_pcd(self._read(self.root, self.manifest, entry["pcd"]), str(self.root / entry["pcd"]))
            desc = np.load(io.BytesIO(self._read(self.root, self.manifest, entry["descriptors"])), allow_pickle=False)
            if desc.shape != (len(xyz), self.codec.dims):
                raise MapPackError(f"{self.root / entry['descriptors']}: {desc.shape} descriptors for {len(xyz)} points",
                                   self.root / entry["descriptors"])
            self._cache[name] = TileData(xyz.astype(np.float64) + self.origin_m, rgb, obs, desc)
        return self._cache[name]

    def tiles_near(self, xy_m: np.ndarray | None, radius_m: float) -> list[str]:
        """Names of tiles whose square comes within ``radius_m`` of ``xy_m`` (all if None)."""
        if xy_m is None:
            return [t["name"] for t in self.tiles]
        lx, ly = np.asarray(xy_m, float)[:2] - self.origin_m[:2]
        out = []
        for t in self.tiles:
            dx = max(t["x_min_m"] - lx, 0.0, lx - (t["x_min_m"] + self.tile_size_m))
            dy = max(t["y_min_m"] - ly, 0.0, ly - (t["y_min_m"] + self.tile_size_m))
            if math.hypot(dx, dy) <= radius_m:
                out.append(t["name"])
        return out

    def load(self, names: list[str] | None = None) -> TileData:
        """Points of the named tiles (all when None), concatenated."""
        names = [t["name"] for t in self.tiles] if names is None else names
        parts = [self.tile(n) for n in names]
        if not parts:
            return TileData(np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0, np.int64),
                            np.zeros((0, self.codec.dims), np.uint8))
        return TileData(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                          ("points_m", "colors", "observations", "descriptors")))

    def keyframes(self) -> dict:
        """Keyframe names, stamps, chainage, centres (k,3) and world_from_cam quaternions (k,4)."""
        text = self._read(self.root, self.manifest, "keyframes.csv").decode()
        rows = list(csv.DictReader(io.StringIO(text)))
        return {
            "names": [r["name"] for r in rows],
            "stamps_s": np.array([float(r["stamp_s"]) for r in rows]),
            "chainage_m": np.array([float(r["chainage_m"]) for r in rows]),
            "centres_m": np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows]).reshape(-1, 3),
            "quat_xyzw": np.array([[float(r[k]) for k in ("qx", "qy", "qz", "qw")] for r in rows]).reshape(-1, 4),
            # packs written before the uncertainty columns: NaN / False
            "sigma_m": np.array([[_num(r.get(k)) for k in ("sigma_along_m", "sigma_across_m", "sigma_up_m")]
                                 for r in rows]).reshape(-1, 3),
            "along_sfm_only": np.array([r.get("along_sfm_only") == "1" for r in rows], bool),
            "along_backed_by": [r.get("along_backed_by") or "" for r in rows],  # "" in older packs
        }


def _num(v: str | None) -> float:
    try:
        return float(v) if v not in (None, "") else math.nan
    except ValueError:
        return math.nan


def read_tile_metadata(path: str | Path) -> tuple[float, float, dict[str, tuple[float, float]]]:
    """Parse a ``pointcloud_map_metadata.yaml``: (x_resolution, y_resolution, {pcd: (x_min, y_min)})."""
    path = Path(path)
    res: dict[str, float] = {}
    tiles: dict[str, tuple[float, float]] = {}
    for n, line in enumerate(path.read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        m = re.fullmatch(r"([xy]_resolution):\s*([-\d.eE+]+)", line)
        if m:
            res[m.group(1)] = float(m.group(2))
            continue
        m = re.fullmatch(r"(\S+\.pcd):\s*\[\s*([-\d.eE+]+)\s*,\s*([-\d.eE+]+)\s*\]", line)
        if not m:
            raise MapPackError(f"{path}:{n}: cannot parse '{line}'", path)
        tiles[m.group(1)] = (float(m.group(2)), float(m.group(3)))
    if "x_resolution" not in res or "y_resolution" not in res:
        raise MapPackError(f"{path}: x_resolution / y_resolution missing", path)
    return res["x_resolution"], res["y_resolution"], tiles


@dataclass(frozen=True)
class PackConfig:
    descriptor_dims: int = 32
    tile_size_m: float = 20.0


def run_mappack(workspace: Path, key: str, dest: Path, segment: dict, crs: str, camera: Camera, source_drive: dict,
                build_settings: dict, config: PackConfig = PackConfig()) -> dict:
    """Write the map pack of ``cleanup/model.npz`` to ``dest``; return its manifest."""
    from scipy.spatial.transform import Rotation

    from geoloc_studio.mapping.stages import mark_done

    workspace = Path(workspace)
    with np.load(workspace / "cleanup" / "model.npz", allow_pickle=False) as z:
        m = {k: z[k] for k in z.files}
    georef = json.loads((workspace / "georef" / "georef.json").read_text())["summary"]
    codec = DescriptorCodec.fit(m["descriptors"], config.descriptor_dims)
    content = MapContent(
        segment=segment,
        crs=crs,
        points_m=m["points_m"],
        colors=m["colors"],
        observations=m["track_len"],
        descriptors=codec.encode(m["descriptors"]),
        codec=codec,
        keyframe_names=[str(n) for n in m["image_names"]],
        keyframe_stamps_s=m["stamps_s"],
        keyframe_chainage_m=m["chainage_m"],
        keyframe_centres_m=m["centres_m"],
        keyframe_quat_xyzw=Rotation.from_matrix(m["world_from_cam_rot"]).as_quat(),
        camera=camera,
        source_drive=source_drive,
        build_settings=build_settings,
        georef=georef,
        tile_size_m=config.tile_size_m,
        keyframe_sigma_m=(np.stack([m["sigma_along_m"], m["sigma_across_m"], m["sigma_up_m"]], 1)
                          if "sigma_along_m" in m else None),
        keyframe_sfm_only=m.get("along_sfm_only"),
        keyframe_along_backing=m.get("along_backed_by"),
    )
    manifest = write_map_pack(content, dest)
    mark_done(workspace, "mappack", key, [Path(dest) / "manifest.json"],
              {"points": manifest["counts"]["points"], "bytes": manifest["bytes"]["total"]})
    return manifest
