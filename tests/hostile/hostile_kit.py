"""The hostile-input catalogue's kit: a tiny real project (GeoTIFF DSM, CSV route, the sample's GPS
element sets), a folder beside it that must never change, and the assertions every case makes.

Every case states its input kind with :func:`case`; ``test_hostile_summary`` counts them.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
import rasterio
from rasterio.transform import Affine, from_origin

ROOT = Path(__file__).resolve().parents[2]
SAMPLE_TLE = ROOT / "sample_projects" / "urban_canyon" / "tle"
GPS_TLE = SAMPLE_TLE / "gps-ops_2022-02-04.txt"
X0, Y0 = 530000.0, 181000.0  # British National Grid, central London
PINHOLE_K = np.array([[525.0, 0.0, 320.0], [0.0, 525.0, 240.0], [0.0, 0.0, 1.0]])  # a 640 x 480 camera

KINDS = ("project file", "routes", "DSM/DTM", "element sets", "drives", "map packs", "CLI numbers", "output paths",
         "concurrent use", "fuzzing", "time budgets")

#: kind -> number of cases (a parametrised test counts once per parameter set), filled at import
REGISTRY: dict[str, int] = dict.fromkeys(KINDS, 0)


def case(kind: str, n: int = 1):
    """Tag a test function as ``n`` cases of input ``kind``."""
    assert kind in KINDS, kind

    def mark(fn):
        REGISTRY[kind] += n
        return fn
    return mark


def cases(kind: str, params: list) -> list:
    """Register one case per parameter set; returns the list for ``pytest.mark.parametrize``."""
    REGISTRY[kind] += len(params)
    return params


PROJECT_TOML = """schema_version = 1
name = "tiny"
crs = "EPSG:27700"

[inputs]
dsm = ["dsm.tif"]
elements = ["tle/gps.txt"]

[inputs.route]
path = "route.csv"

[forecast]
sample_spacing_m = 10.0
azimuth_step_deg = 10.0
max_distance_m = 60.0
start_utc = 2022-02-04T06:00:00Z
end_utc = 2022-02-04T06:20:00Z
step_s = 600
constellations = ["gps"]
min_segment_length_m = 20.0
merge_gap_m = 10.0
margin_m = 10.0
"""


def write_tif(path: Path, z: np.ndarray, transform: Affine, crs="EPSG:27700", nodata=-9999.0, dtype="float32") -> Path:
    with rasterio.open(path, "w", driver="GTiff", width=z.shape[1], height=z.shape[0], count=1, dtype=dtype,
                       crs=crs, transform=transform, nodata=nodata) as ds:
        ds.write(z.astype(dtype), 1)
    return path


def canyon_heights() -> np.ndarray:
    """400 x 400 m at 1 m: flat 10 m ground, 50 m walls 6 m either side of the route from 80 to 140 m."""
    z = np.full((400, 400), 10.0, np.float32)
    # the route runs east along y = Y0 + 200 (row 200) from x = X0 (col 100) to X0 + 200 (col 300)
    z[150:194, 180:240] = 50.0
    z[206:250, 180:240] = 50.0
    return z


def make_project(root: Path, toml: str = PROJECT_TOML) -> Path:
    """The tiny project at ``root``; returns its folder."""
    root.mkdir(parents=True, exist_ok=True)
    write_tif(root / "dsm.tif", canyon_heights(), from_origin(X0 - 100, Y0 + 400, 1, 1))
    (root / "route.csv").write_text(f"x,y\n{X0},{Y0 + 200.5}\n{X0 + 200},{Y0 + 200.5}\n")
    (root / "tle").mkdir(exist_ok=True)
    shutil.copy(GPS_TLE, root / "tle" / "gps.txt")
    (root / "project.toml").write_text(toml)
    return root


def snapshot(base: Path, skip: tuple[Path, ...] = ()) -> dict:
    """Every entry under ``base`` (not following symlinks) with its type, mode, size and content hash,
    except the folders/files in ``skip``; two snapshots are equal iff nothing there changed."""
    out = {}
    skip = tuple(Path(s) for s in skip)
    for dirpath, dirnames, filenames in os.walk(base, followlinks=False):
        here = Path(dirpath)
        dirnames[:] = [d for d in dirnames if not any((here / d) == s for s in skip)]
        for name in dirnames + filenames:
            p = here / name
            if any(p == s for s in skip):
                continue
            st = p.lstat()
            entry = (stat.S_IFMT(st.st_mode), st.st_mode & 0o7777)
            if stat.S_ISREG(st.st_mode):
                entry += (st.st_size, hashlib.sha256(p.read_bytes()).hexdigest())
            elif stat.S_ISLNK(st.st_mode):
                entry += (os.readlink(p),)
            out[str(p.relative_to(base))] = entry
    return out


@dataclass
class World:
    """``base/victim`` (someone else's files), ``base/proj`` (the project), nothing else."""

    base: Path
    project: Path
    victim: Path
    before: dict = field(default_factory=dict)

    def freeze(self, *allowed: Path) -> None:
        """Remember everything outside the project (and outside ``allowed`` outputs)."""
        self._allowed = (self.project, *allowed)
        self.before = snapshot(self.base, self._allowed)
        self._project_file = (self.project / "project.toml").read_bytes() if (self.project / "project.toml").is_file() else None

    def assert_untouched(self, project_file_too: bool = True) -> None:
        assert snapshot(self.base, self._allowed) == self.before, "something outside the project changed"
        if project_file_too and self._project_file is not None:
            assert (self.project / "project.toml").read_bytes() == self._project_file, "the project file changed"


def make_world(tmp_path: Path, toml: str = PROJECT_TOML) -> World:
    victim = tmp_path / "victim"
    (victim / "sub").mkdir(parents=True)
    (victim / "important.txt").write_text("someone's work\n")
    (victim / "sub" / "keep.bin").write_bytes(os.urandom(256))
    project = make_project(tmp_path / "proj", toml)
    w = World(tmp_path, project, victim)
    w.freeze()
    return w


def run(capsys, *argv: str) -> tuple[int, str, str]:
    """The CLI in-process: (exit code, stdout, stderr)."""
    from geoloc_studio.cli.main import main

    capsys.readouterr()
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def assert_refused(result: tuple[int, str, str], code: int, *needles: str) -> str:
    """Exit ``code``, no traceback, and every needle (file name, key, problem words) in the output."""
    rc, out, err = result
    text = out + err
    assert "Traceback" not in text, text
    assert rc == code, f"exit {rc}, expected {code}:\n{text}"
    for needle in needles:
        assert needle in text, f"{needle!r} not in:\n{text}"
    return text


def with_toml(old: str, new: str, toml: str = PROJECT_TOML) -> str:
    assert old in toml, old
    return toml.replace(old, new)


needs_tle = pytest.mark.skipif(not GPS_TLE.exists(), reason="the sample project's element sets are missing")
