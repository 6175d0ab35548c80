"""Is a segment's map pack there, intact (checksums), built for this segment, and how big is it
against the papers' figures."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from geoloc_studio.qa.config import QaConfig


@dataclass
class PackCheck:
    path: str  # project-relative
    present: bool
    valid: bool = False
    error: str | None = None
    built_for: dict | None = None  # the segment as the pack's manifest records it
    matches_segment: bool = False  # built for the segment's current start and end
    crs: str | None = None
    source_drive: str | None = None
    created_utc: str | None = None
    points: int = 0
    keyframes: int = 0
    tiles: int = 0
    bytes_total: int = 0
    mapped_length_m: float | None = None
    bytes_per_100m: float | None = None
    vs_servcity: float | None = None  # bytes per 100 m / the paper's 30 MB per 100 m
    vs_vpcm: float | None = None  # / the VPCM paper's ~0.15 MB per 100 m
    georef_rmse_m: float | None = None
    pack: object = field(default=None, repr=False)  # the open MapPack when valid

    def to_dict(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k != "pack"}
        return d


def open_verified(path: Path, root: Path):
    """``(MapPack, "")`` for the pack folder ``path`` when its manifest parses and every checksum
    verifies, else ``(None, why)`` with ``root/`` cut from the message. The one pack check of QA
    and the export."""
    from geoloc_studio.mapping.mappack import MapPack, MapPackError

    try:
        return MapPack.open(path, verify=True), ""
    except MapPackError as exc:
        return None, str(exc).replace(f"{root}/", "")


def built_for_segment(manifest: dict, start_m: float, end_m: float) -> bool:
    """Whether the pack's manifest says it was built for ``start_m``..``end_m`` (to 1 cm)."""
    built = manifest.get("segment") or {}
    try:
        return abs(float(built.get("start_m")) - start_m) < 0.01 and abs(float(built.get("end_m")) - end_m) < 0.01
    except (TypeError, ValueError, AttributeError):
        return False


def check_pack(project, segment, config: QaConfig) -> PackCheck:
    """Open ``PROJECT/maps/<segment id>`` verifying every checksum; never raises for a bad pack."""
    from geoloc_studio.mapping.jobs import pack_path_for

    path = pack_path_for(project, segment.id)
    rel = project.relative(path)
    if not (path / "manifest.json").exists():
        return PackCheck(rel, present=path.exists(), error=f"no map pack at {rel}")
    pack, error = open_verified(path, project.root)
    if pack is None:
        return PackCheck(rel, present=True, error=error)
    m = pack.manifest
    built = m.get("segment") or {}
    matches = built_for_segment(m, segment.start_m, segment.end_m)
    per100 = m.get("bytes_per_100m")
    mb = per100 / 1e6 if isinstance(per100, (int, float)) else None
    counts, total = m.get("counts", {}), m.get("bytes", {}).get("total", 0)
    return PackCheck(
        rel, present=True, valid=True, built_for=built, matches_segment=matches, crs=m.get("crs"),
        source_drive=(m.get("source_drive") or {}).get("name"), created_utc=m.get("created_utc"),
        points=int(counts.get("points", 0)), keyframes=int(counts.get("keyframes", 0)), tiles=int(counts.get("tiles", 0)),
        bytes_total=int(total), mapped_length_m=m.get("mapped_length_m"), bytes_per_100m=per100,
        vs_servcity=mb / config.servcity_mb_per_100m if mb is not None else None,
        vs_vpcm=mb / config.vpcm_mb_per_100m if mb is not None else None,
        georef_rmse_m=(m.get("georef") or {}).get("rmse_m"), pack=pack)
