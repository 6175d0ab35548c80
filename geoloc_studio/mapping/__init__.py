"""Visual maps of the GNSS-denied segments: keyframes -> pycolmap SfM -> georeferencing -> cleanup ->
map pack, each stage resumable; relocalisation of another drive against a pack.

Entry points: `build_map` (one segment, with a `BuildConfig`), `JobQueue` / `MapJob` (builds in
the background, recorded in the project), `MapPack` (open a pack), `relocalise_project` and its
saved runs (`load_run`, `saved_runs`). Importing this package loads no pycolmap, open3d or cv2.
"""

from geoloc_studio.mapping.build import BuildConfig, BuildInputs, BuildResult, build_map
from geoloc_studio.mapping.jobs import JobQueue, MapJob, run_job
from geoloc_studio.mapping.mappack import MapPack, MapPackError, write_map_pack
from geoloc_studio.mapping.relocalise import load_run, relocalise_project, run_path, save_run, saved_runs

__all__ = [
    "BuildConfig", "BuildInputs", "BuildResult", "JobQueue", "MapJob", "MapPack", "MapPackError", "build_map",
    "load_run", "relocalise_project", "run_job", "run_path", "save_run", "saved_runs", "write_map_pack",
]
