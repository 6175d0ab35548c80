"""One share of a segment's keyframes, COLMAP's SIFT on one thread in a process of its own
(``sfm.extract_in_name_order`` starts one per core: pycolmap holds the GIL while it extracts,
so two threads of it took as long as one).

Run as ``python -m geoloc_studio.mapping.sift_shard JOB``, JOB a JSON file: ``images`` (folder),
``names`` (this shard's), ``out`` (folder), ``max_num_features``, ``first_octave``, ``detector``
(more SIFT options), ``stop``
(a path). Writes ``out/<name>.npz`` (``xy``, ``desc``) atomically for each name in turn, and
stops between images once the stop file exists. A process, not a multiprocessing worker: a
build may run inside a dask worker, which is daemonic and may not have multiprocessing children.
"""

from __future__ import annotations

import io
import json
import sys
from pathlib import Path

import numpy as np

from geoloc_studio.fsutil import atomic_write_bytes


def run(job: dict) -> None:
    import pycolmap

    from geoloc_studio.mapping.features import colmap_sift_file

    pycolmap.logging.minloglevel = 1  # warnings and errors only: keep job logs readable
    for name in job["names"]:
        if Path(job["stop"]).exists():
            return
        xy, desc = colmap_sift_file(str(Path(job["images"]) / name), job["max_num_features"], job["first_octave"],
                                    job["detector"])
        buf = io.BytesIO()
        np.savez(buf, xy=xy, desc=desc)
        atomic_write_bytes(Path(job["out"]) / f"{name}.npz", buf.getvalue())


if __name__ == "__main__":
    run(json.loads(Path(sys.argv[1]).read_text()))
