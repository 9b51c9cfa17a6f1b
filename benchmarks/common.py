"""Small helpers shared by the benchmark suite: statistics, fits, environment, FMU folder."""

from __future__ import annotations

import hashlib
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: the suite builds its own copy of the FMUs (so it never races with a build in build/fmus)
DEFAULT_FMU_DIR = ROOT / "build" / "benchmark-fmus"
RESULTS_DIR = ROOT / "benchmarks" / "results"


def median(values):
    return float(statistics.median(values))


def stats(values) -> dict:
    """median, min, max and the raw values of a list of measurements."""
    values = [float(v) for v in values]
    return {"median": median(values), "min": min(values), "max": max(values), "runs": values}


def loglog_exponent(ns, costs) -> float:
    """Least-squares slope of log(cost) against log(N): cost ~ N**slope."""
    xs = [math.log(n) for n in ns]
    ys = [math.log(c) for c in costs]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx


def source_hash() -> str:
    """Short content hash of fmus/ and orchestration/ (*.py): names the code that was measured
    (the suite does not use git)."""
    digest = hashlib.sha256()
    for folder in ("fmus", "orchestration"):
        for path in sorted((ROOT / folder).rglob("*.py")):
            digest.update(str(path.relative_to(ROOT)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:12]


def environment() -> dict:
    import numpy

    try:
        import fmpy
        fmpy_version = fmpy.__version__
    except Exception:  # pragma: no cover
        fmpy_version = "?"
    try:
        from importlib.metadata import version
        pythonfmu_version = version("pythonfmu")
    except Exception:  # pragma: no cover
        pythonfmu_version = "?"
    return {
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "python": sys.version.split()[0],
        "numpy": numpy.__version__,
        "fmpy": fmpy_version,
        "pythonfmu": pythonfmu_version,
        "machine": platform.machine(),
        "processor": _cpu_model(),
        "cpus": os.cpu_count(),
        "load_average_start": list(os.getloadavg()),
        "source_hash": source_hash(),
    }


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "?"


def build_fmus(fmu_dir: Path) -> Path:
    """Build the FMUs into ``fmu_dir`` when missing or older than fmus/ (the public API does
    the check; the build runs in a subprocess)."""
    from orchestration.api import ensure_fmus

    return Path(ensure_fmus(fmu_dir))


def run_subprocess_json(args: list[str], timeout: float = 600.0) -> dict:
    """Run ``python -m benchmarks.<module> args`` in a fresh interpreter; return its JSON line."""
    import json

    completed = subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True,
                               text=True, timeout=timeout)
    if completed.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({completed.returncode}):\n"
                           f"{completed.stderr[-2000:]}")
    lines = [line for line in completed.stdout.splitlines() if line.startswith("{")]
    if not lines:
        raise RuntimeError(f"{' '.join(args)} printed no JSON:\n{completed.stdout[-2000:]}")
    return json.loads(lines[-1])
