"""One share of a segment's image pairs, matched and verified by COLMAP on one thread in a
process of its own (``sfm.match_travel_pairs`` starts one per core).

Run as ``python -m geoloc_studio.mapping.match_shard JOB``, JOB a pickled :class:`ShardJob`. It
prints the number of pairs of every chunk it has finished, one line each, and stops between
chunks once the job's stop file exists.
"""

from __future__ import annotations

import pickle
import sys
from dataclasses import dataclass
from pathlib import Path

from geoloc_studio.fsutil import atomic_write_text


@dataclass(frozen=True)
class ShardJob:
    db_path: str  # this shard's own copy of the database
    pairs_file: str
    pairs: list[tuple[str, str]]  # image names
    matching: object  # pycolmap.FeatureMatchingOptions, one thread
    verification: object  # pycolmap.TwoViewGeometryOptions
    chunk: int
    stop_path: str


def run(job: ShardJob) -> None:
    import pycolmap

    pycolmap.logging.minloglevel = 1  # warnings and errors only: keep job logs readable
    for a in range(0, len(job.pairs), job.chunk):
        if Path(job.stop_path).exists():
            return
        part = job.pairs[a:a + job.chunk]
        atomic_write_text(Path(job.pairs_file), "".join(f"{x} {y}\n" for x, y in part))
        pycolmap.match_image_pairs(database_path=job.db_path, matching_options=job.matching,
                                   pairing_options=pycolmap.ImportedPairingOptions(match_list_path=job.pairs_file),
                                   verification_options=job.verification, device=pycolmap.Device.cpu)
        print(len(part), flush=True)


if __name__ == "__main__":
    run(pickle.loads(Path(sys.argv[1]).read_bytes()))
