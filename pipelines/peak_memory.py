"""Run a command and report its wall time and peak memory, the process tree's included.

    python pipelines/peak_memory.py -- pano-dataset build --env house2 --no-raw --out /tmp/x

A build's workers are forked: their RSS counts pages they share with each other and the main
process. This samples every 0.2 s the tree's summed PSS (proportional set size: shared pages
split between their sharers, so the sum is the memory the tree really holds) and each
process's RSS, and prints the peaks.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path


def _tree(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        try:
            for task in Path(f"/proc/{p}/task").iterdir():
                todo += [int(k) for k in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _kb(path: str, field: str) -> int:
    try:
        for line in Path(path).read_text().splitlines():
            if line.startswith(field):
                return int(line.split()[1])
    except (OSError, ValueError):
        pass
    return 0


def main() -> int:
    argv = sys.argv[1:]
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    if argv[:1] == ["--"]:
        argv = argv[1:]
    if not argv:
        sys.exit(__doc__)
    t0 = time.time()
    proc = subprocess.Popen(argv)
    peak_pss = peak_main = peak_worker = 0
    while proc.poll() is None:
        pids = _tree(proc.pid)
        pss = sum(_kb(f"/proc/{p}/smaps_rollup", "Pss:") for p in pids)
        rss = {p: _kb(f"/proc/{p}/status", "VmRSS:") for p in pids}
        peak_pss = max(peak_pss, pss)
        peak_main = max(peak_main, rss.get(proc.pid, 0))
        peak_worker = max([peak_worker] + [v for p, v in rss.items() if p != proc.pid])
        time.sleep(0.2)
    wall = time.time() - t0
    print(f"peak_memory: exit {proc.returncode}, wall {wall:.0f} s, peak tree PSS "
          f"{peak_pss / 1024:.0f} MiB, peak main RSS {peak_main / 1024:.0f} MiB, peak worker "
          f"RSS {peak_worker / 1024:.0f} MiB", file=sys.stderr)
    return proc.returncode


if __name__ == "__main__":
    sys.exit(main())
