"""The project model on its own engine (``project/schema.py``) against the same schema on pydantic.

Two costs, each measured for both engines in the same run, interleaved:
- a fresh process importing the model and loading the sample project (what every app start and
  every CLI command pays before its own work), in CPU time of the child;
- validating a large project in one process (``--segments`` segments, as many map builds): a
  city-scale project file, where pydantic's compiled validators could win.

The pydantic side is ``project/model.py``'s own source with only the engine import swapped
(as ``tests/test_project_schema.py`` does), so both validate the very same rules.

    .venv/bin/python benchmarks/bench_project_model.py [--runs 11] [--segments 2000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "sample_projects" / "urban_canyon"

MODEL_ON_PYDANTIC = r"""
import importlib.util, sys
from pathlib import Path
import geoloc_studio.project.model as ours
source = Path(ours.__file__).read_text(encoding="utf-8")
start = source.index("from geoloc_studio.project.schema import")
source = source.replace(source[start:source.index(")", start) + 1],
                        "from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator, model_validator")
spec = importlib.util.spec_from_loader("model_on_pydantic", loader=None)
theirs = importlib.util.module_from_spec(spec)
sys.modules[spec.name] = theirs
exec(compile(source, "model_on_pydantic.py", "exec"), theirs.__dict__)
"""

# The child's CPU from its start to the sample validated. For pydantic the model module is
# imported too (its source is read from it), so the schema module's own import is inside both.
CHILD = r"""
import sys, time, tomllib
from pathlib import Path
engine, sample = sys.argv[1], Path(sys.argv[2])
if engine == "pydantic":
    exec(sys.argv[3])
    model = theirs
else:
    import geoloc_studio.project.model as model
doc = tomllib.loads((sample / "project.toml").read_text(encoding="utf-8"))
model.ProjectModel.model_validate(doc, context={model.CRS_LATER: True})
print(time.process_time())
"""


# As an installed package starts: its bytecode cached (a scratch cache, whatever the shell says).
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
CHILD_ENV["PYTHONPYCACHEPREFIX"] = tempfile.mkdtemp(prefix="bench_project_model_pyc_")


def fresh_start_s(engine: str) -> float:
    out = subprocess.run([sys.executable, "-c", CHILD, engine, str(SAMPLE), MODEL_ON_PYDANTIC], capture_output=True,
                         text=True, check=True, cwd=ROOT, env=CHILD_ENV)
    return float(out.stdout.split()[-1])


def big_doc(n: int) -> dict:
    import tomllib

    doc = tomllib.loads((SAMPLE / "project.toml").read_text(encoding="utf-8"))
    doc["segments"] = [{"id": f"seg-{i:05d}", "start_m": 100.0 * i, "end_m": 100.0 * i + 50.0, "mode": "visual",
                        "source": "auto", "note": ""} for i in range(n)]
    doc["map_builds"] = [{"segment_id": f"seg-{i:05d}", "drive": "clip_foxglove", "status": "done",
                          "map_pack": f"maps/seg-{i:05d}", "stats": {"frames": 70, "error_m": 0.04}} for i in range(n)]
    return doc


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=11)
    parser.add_argument("--segments", type=int, default=2000)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}")
    for engine in ("schema", "pydantic"):
        fresh_start_s(engine)  # bytecode cached
    starts: dict[str, list[float]] = {"schema": [], "pydantic": []}
    for _ in range(args.runs):
        for engine in starts:
            starts[engine].append(fresh_start_s(engine))
    ours_s, theirs_s = statistics.median(starts["schema"]), statistics.median(starts["pydantic"])
    print(f"fresh process, import the model + load the sample ({args.runs} runs, child CPU):")
    print(f"  schema.py   median {1e3 * ours_s:6.1f} ms")
    print(f"  pydantic    median {1e3 * theirs_s:6.1f} ms")
    print(f"  ratio schema / pydantic  {ours_s / theirs_s:.2f}x")

    import geoloc_studio.project.model as ours

    namespace: dict = {}
    exec(MODEL_ON_PYDANTIC, namespace)
    theirs = namespace["theirs"]
    doc = big_doc(args.segments)
    times: dict[str, list[float]] = {"schema": [], "pydantic": []}
    for _ in range(5):
        for name, module in (("schema", ours), ("pydantic", theirs)):
            t = time.process_time()
            module.ProjectModel.model_validate(doc, context={module.CRS_LATER: True})
            times[name].append(time.process_time() - t)
    a, b = statistics.median(times["schema"]), statistics.median(times["pydantic"])
    print(f"validate a project of {args.segments} segments and {args.segments} map builds (median of 5):")
    print(f"  schema.py   {1e3 * a:7.1f} ms")
    print(f"  pydantic    {1e3 * b:7.1f} ms")
    print(f"  ratio schema / pydantic  {a / b:.2f}x")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
