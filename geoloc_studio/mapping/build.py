"""The map build pipeline: keyframes -> sfm -> georef -> cleanup -> mappack, each stage skipped
when its marker says it already ran with the same settings and inputs."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geoloc_studio.mapping.cleanup import CleanupConfig, run_cleanup
from geoloc_studio.mapping.frames import Camera, Frame, GnssFix
from geoloc_studio.mapping.georef import GeorefConfig, run_georef
from geoloc_studio.mapping.keyframes import KeyframeConfig, load_keyframes, run_keyframes
from geoloc_studio.mapping.mappack import MapPack, PackConfig, PackManifest, run_mappack
from geoloc_studio.mapping.sfm import SfmConfig, run_sfm
from geoloc_studio.mapping.stages import config_dict, is_done, note_elapsed, read_marker, stage_key
from geoloc_studio.progress import Progress, check_cancel

# Bumped when a stage's algorithm changes its output for the same settings, so that a
# workspace made by older code is rebuilt from that stage on instead of being reused.
STAGE_VERSIONS = {"keyframes": 3, "sfm": 3, "georef": 9, "cleanup": 1, "mappack": 3}
# Rough share of build time per stage, for one overall progress fraction.
_WEIGHTS = {"keyframes": 0.15, "sfm": 0.7, "georef": 0.02, "cleanup": 0.05, "mappack": 0.08}


@dataclass(frozen=True)
class BuildConfig:
    keyframes: KeyframeConfig = field(default_factory=KeyframeConfig)
    sfm: SfmConfig = field(default_factory=SfmConfig)
    georef: GeorefConfig = field(default_factory=GeorefConfig)
    cleanup: CleanupConfig = field(default_factory=CleanupConfig)
    pack: PackConfig = field(default_factory=PackConfig)


@dataclass
class BuildInputs:
    """What a build needs; ``load_drive`` is only called when the keyframes must be (re)made."""

    segment_id: str
    start_m: float
    end_m: float
    margin_m: float
    crs: str
    route_xy_m: np.ndarray
    route_chainage_m: np.ndarray
    source_drive: dict  # name, path, sha256 (+ geoid_height_m when the fixes' heights were shifted)
    load_drive: Callable[[], tuple[Sequence[Frame], Sequence[GnssFix], Camera]]
    ground_m: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None  # z(x, y) of the bare ground (DTM)
    ground_source: str = ""  # what ground_m reads (e.g. the DTM's sha256), for the stage keys
    load_walls: Callable[[], object] | None = None  # the segment's WallField, only made if georef runs
    walls_source: str = ""  # what load_walls reads (the DSM tiles' sha256), for the stage keys
    # the drive's wheel odometry (an OdometryTrack, None without an odometry topic), read only if georef runs
    load_odometry: Callable[[], object] | None = None
    odometry_source: str = ""  # which topic load_odometry reads (the drive's sha256 is upstream already)

    @property
    def window_m(self) -> tuple[float, float]:
        return (self.start_m - self.margin_m, self.end_m + self.margin_m)


@dataclass
class BuildResult:
    manifest: dict
    stage_s: dict[str, float] = field(default_factory=dict)  # this run (~0 for skipped stages)
    made_s: dict[str, float] = field(default_factory=dict)  # the run that made each stage's outputs
    skipped: list[str] = field(default_factory=list)
    info: dict[str, dict] = field(default_factory=dict)
    keyframes: int = 0
    pack: PackManifest | None = None  # the typed view of ``manifest``
    sfm_steps_s: dict[str, float] = field(default_factory=dict)  # SfM's own steps, as made (see SFM_STEPS)
    segment_m: float = 0.0  # the segment's length (without margins), for the time per 100 m

    def describe_stages(self) -> str:
        """Every stage's time as made (a skipped stage's from the run that made it), SfM's steps
        inside it, and the total per 100 m of segment."""
        parts = []
        for k, v in self.stage_s.items():
            made = self.made_s.get(k, v)
            text = f"{k} {made:.1f} s" + (" (earlier run)" if k in self.skipped else "")
            if k == "sfm" and self.sfm_steps_s:
                reused = (self.info.get("sfm") or {}).get("reused_steps", [])
                text += " (" + ", ".join(f"{SFM_STEPS[n]} {t:.1f}" + (" earlier run" if n in reused else "")
                                         for n, t in self.sfm_steps_s.items()) + ")"
            parts.append(text)
        total = sum(self.made_s.values())
        per = f" = {total / self.segment_m * 100:.0f} s per 100 m of segment" if self.segment_m > 0 else ""
        return ", ".join(parts) + f"; total {total:.1f} s{per}"


# SfM's steps (their markers) and how build-map names them; the rest of the sfm stage is the export
SFM_STEPS = {"sfm_extract": "SIFT", "sfm_match": "matching", "sfm_map": "mapping", "sfm_priors": "GNSS priors"}


def stage_keys(inputs: BuildInputs, config: BuildConfig) -> dict[str, str]:
    """The key of every stage: its settings plus everything upstream of it."""
    keys: dict[str, str] = {}
    # the geoid height changes every fix's height, so it is part of the input like the file itself
    upstream = [inputs.source_drive.get("sha256", ""), repr(inputs.source_drive.get("geoid_height_m")),
                repr(inputs.window_m), inputs.crs,
                repr(np.round(inputs.route_xy_m, 3).tolist()[:2]), str(len(inputs.route_xy_m))]
    for name in STAGES:
        cfg = getattr(config, name if name != "mappack" else "pack")
        extra = [inputs.ground_source, inputs.walls_source, inputs.odometry_source] if name == "georef" else []
        if name == "sfm" and config.sfm.pose_priors:  # the priors are the camera centres: fix minus lever arm
            extra = [repr(config.georef.antenna_above_camera_m)]
        keys[name] = stage_key(cfg, [*upstream, f"{name} v{STAGE_VERSIONS[name]}", *extra])
        upstream = [keys[name]]
    return keys


class GeorefInputs:
    """The georef stage's DSM wall field and wheel odometry (None where the settings or the
    project have none), read once: on a thread of its own from :meth:`start` on, or at
    :meth:`get`. SfM's incremental mapping runs on one core; reading these beside it (seg-002:
    1.8 s for the walls, 3.7 s for the odometry at load 4) takes them off the build's path."""

    def __init__(self, inputs: BuildInputs, config: BuildConfig):
        self.inputs, self.config = inputs, config
        self.thread: threading.Thread | None = None
        self.lock = threading.Lock()
        self.result: tuple | None = None
        self.error: Exception | None = None

    def _read(self) -> None:
        i, g = self.inputs, self.config.georef
        try:
            walls = i.load_walls() if g.wall_shift_sigma_m > 0 and i.load_walls is not None else None
            odometry = i.load_odometry() if g.use_odometry and i.load_odometry is not None else None
            self.result = (walls, odometry)
        except Exception as exc:  # noqa: BLE001 -- raised where the georef stage asks for them, as if read there
            self.error = exc

    def start(self) -> None:
        with self.lock:
            if self.thread is None:
                self.thread = threading.Thread(target=self._read, daemon=True, name="georef-inputs")
                self.thread.start()

    def get(self) -> tuple:
        """(walls, odometry), read by now (waits for the thread, or reads them here)."""
        with self.lock:
            if self.thread is None:
                self._read()
        if self.thread is not None:
            self.thread.join()
        if self.error is not None:
            raise self.error
        return self.result


@dataclass
class StageRun:
    """What every stage of one build reads: the inputs, the settings, the workspace (files in,
    files out), the pack folder, each stage's key, cancel and the log."""

    inputs: BuildInputs
    config: BuildConfig
    workspace: Path
    pack_dir: Path
    keys: dict[str, str]
    cancel: threading.Event | None
    say: Callable[[str], None]
    what: str
    georef_inputs: GeorefInputs
    # read the georef stage's inputs while SfM maps (False: in the georef stage, as before session 10)
    read_ahead: bool = True

    def camera(self) -> Camera:
        return Camera.from_dict(load_keyframes(self.workspace)["camera"])


def _keyframes(run: StageRun, progress: Progress) -> dict:
    i = run.inputs
    frames, fixes, camera = i.load_drive()
    return run_keyframes(frames, fixes, camera, i.route_xy_m, i.route_chainage_m, i.window_m, run.workspace,
                         run.keys["keyframes"], run.config.keyframes, progress, run.cancel, segment_m=(i.start_m, i.end_m))


def _sfm(run: StageRun, progress: Progress) -> dict:
    # the mapping keeps one core: the georef stage's inputs are read on the other meanwhile
    ahead = run.georef_inputs.start if run.read_ahead else None
    return run_sfm(run.workspace, run.camera(), run.keys["sfm"], run.config.sfm, progress, run.cancel,
                   run.config.georef.antenna_above_camera_m, on_mapping=ahead)


def _georef(run: StageRun, progress: Progress) -> dict:
    i = run.inputs
    if run.config.georef.wall_shift_sigma_m > 0:
        if i.load_walls is not None:
            run.say("georef: building the DSM's wall field")
            progress(0.0, "building the DSM's wall field")
        else:
            run.say("georef: no DTM in the project, so no wall term (the DSM alone cannot say what is ground)")
    reads_odometry = run.config.georef.use_odometry and i.load_odometry is not None
    if reads_odometry:
        progress(0.1, "reading the wheel odometry")
    walls, odometry = run.georef_inputs.get()
    if reads_odometry:
        run.say("georef: " + (f"wheel odometry {odometry.summary()}" if odometry is not None
                              else "the drive has no odometry topic: along-track distance from SfM and GNSS"))
    progress(0.2, "similarity, refinement along the route, uncertainty")
    return run_georef(run.workspace, run.keys["georef"], run.config.georef, f"georeferencing {run.what}",
                      i.route_xy_m, i.route_chainage_m, i.ground_m, walls, odometry)


def _cleanup(run: StageRun, progress: Progress) -> dict:
    i = run.inputs
    return run_cleanup(run.workspace, run.keys["cleanup"], i.route_xy_m, i.route_chainage_m, i.window_m,
                       run.config.cleanup)


def _mappack(run: StageRun, progress: Progress) -> dict:
    i, config = run.inputs, run.config
    segment = {"id": i.segment_id, "start_m": i.start_m, "end_m": i.end_m, "margin_m": i.margin_m}
    settings = {f.name: config_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    manifest = run_mappack(run.workspace, run.keys["mappack"], run.pack_dir, segment, i.crs, run.camera(),
                           i.source_drive, settings, config.pack)
    return {"points": manifest["counts"]["points"], "bytes": manifest["bytes"]["total"],
            "bytes_per_100m": manifest["bytes_per_100m"], "bytes_per_100m_segment": manifest["bytes_per_100m_segment"]}


# Each stage: a function of the run (files in the workspace -> files in the workspace) and its progress.
STAGE_TABLE: dict[str, Callable[[StageRun, Progress], dict]] = {
    "keyframes": _keyframes, "sfm": _sfm, "georef": _georef, "cleanup": _cleanup, "mappack": _mappack}
STAGES = tuple(STAGE_TABLE)


def build_map(
    inputs: BuildInputs,
    workspace: Path,
    pack_dir: Path,
    config: BuildConfig = BuildConfig(),
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    log: Callable[[str], None] | None = None,
    read_ahead: bool = True,
) -> BuildResult:
    """Run (or resume) the whole build of one segment; return the pack manifest and timings.
    ``read_ahead``: read the georef stage's DSM walls and odometry while SfM maps (the same pack)."""
    workspace = Path(workspace)
    workspace.mkdir(parents=True, exist_ok=True)
    keys = stage_keys(inputs, config)
    say = log or (lambda _m: None)
    result = BuildResult(manifest={})
    done_share = 0.0
    what = f"segment {inputs.segment_id}"

    def sub(stage: str) -> Progress:
        base = done_share

        def p(frac: float, msg: str) -> None:
            if progress is not None:
                progress(base + _WEIGHTS[stage] * frac, f"{stage}: {msg}")
        return p

    run = StageRun(inputs, config, workspace, Path(pack_dir), keys, cancel, say, what, GeorefInputs(inputs, config),
                   read_ahead)
    for stage in STAGES:
        check_cancel(cancel, f"build of {what}")
        t0 = time.perf_counter()
        done = is_done(workspace, stage, keys[stage])
        if done and stage == "mappack":  # a pack written elsewhere is not this one
            outputs = (read_marker(workspace, stage) or {}).get("outputs", {})
            done = str((Path(pack_dir) / "manifest.json").resolve()) in outputs
        if done:
            result.skipped.append(stage)
            say(f"{stage}: already done, skipped")
        else:
            say(f"{stage}: running")
            info = STAGE_TABLE[stage](run, sub(stage))
            result.info[stage] = info
            say(f"{stage}: done {info}")
        result.stage_s[stage] = time.perf_counter() - t0
        if stage in result.skipped:
            result.made_s[stage] = float((read_marker(workspace, stage) or {}).get("elapsed_s", float("nan")))
        else:
            note_elapsed(workspace, stage, result.stage_s[stage])
            result.made_s[stage] = result.stage_s[stage]
        done_share += _WEIGHTS[stage]
        if progress is not None:
            progress(done_share, f"{stage}: done")
    pack = MapPack.open(pack_dir)
    result.manifest, result.pack = pack.manifest, pack.info
    result.segment_m = inputs.end_m - inputs.start_m
    for step in SFM_STEPS:
        elapsed = ((read_marker(workspace, step) or {}).get("info") or {}).get("elapsed_s")
        if elapsed is not None:
            result.sfm_steps_s[step] = float(elapsed)
    result.keyframes = len(load_keyframes(workspace)["keyframes"])
    return result
