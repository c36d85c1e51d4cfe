"""Helpers shared by the benchmark scripts: machine description, timing, result files."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def machine() -> str:
    """Cores and CPU model, e.g. ``2 cores, Intel(R) Xeon(R) ...``."""
    model = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}"


def best_of(fn: Callable[[], object], repeat: int = 5) -> float:
    """Best wall time in seconds over ``repeat`` runs (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def record(name: str, payload: dict) -> Path:
    """Write ``payload`` (plus date and machine) to ``benchmarks/results/<name>.json``."""
    RESULTS.mkdir(exist_ok=True)
    payload = {"date": _dt.date.today().isoformat(), "machine": machine(), **payload}
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(payload, indent=2) + "\n")
    return path


def write_generated_block(
    path: Path, script: str, body: str, section: str, new_section: str, before: str | None = None
) -> None:
    """Put ``body`` into the generated block of ``script`` (``real_clouds.py``, ...) in ``path``.

    The block (between ``<!-- script: begin generated block -->`` and its end marker, under a "Latest
    run" title) replaces the old one; without one it goes at the start of ``section``; without that
    section, ``new_section`` (the section's head and intro) and the block go before the line ``before``
    when there is one, else at the end."""
    begin, end = f"<!-- {script}: begin generated block -->", f"<!-- {script}: end generated block -->"
    title = f"### Latest run (written by `benchmarks/{script}`: rerun it rather than edit this block)\n\n"
    block = f"{begin}\n{title}{body}{end}"
    text = path.read_text()
    if begin in text and end in text:
        a, b = text.index(begin), text.index(end) + len(end)
        text = text[:a] + block + text[b:]
    elif section in text:
        a = text.index(section) + len(section)
        text = text[:a] + "\n" + block + "\n" + text[a:]
    elif before is not None and before in text:
        a = text.index(before)
        text = text[:a] + new_section + block + "\n\n" + text[a:]
    else:
        text = text.rstrip() + "\n\n" + new_section + block + "\n"
    path.write_text(text)
