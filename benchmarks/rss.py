"""Peak RSS of this process for the benchmarks: VmHWM, its own high-water mark. Not
`ru_maxrss`: Linux carries that across fork and exec, so a child started by a large
process (a benchmark's parent holding its data) would report the parent's peak."""

from __future__ import annotations

import resource
from pathlib import Path


def peak_rss_mb() -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
