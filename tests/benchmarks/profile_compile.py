"""Where a cold first run's time goes: numba's compilations of one `drakevs` command, timed by numba's event API.

Run: NUMBA_CACHE_DIR=$(mktemp -d) python tests/benchmarks/profile_compile.py run --task seed2 --method hybrid
     --out /tmp/profile-run
The arguments are the command line's (`drakevs ...`). An empty NUMBA_CACHE_DIR makes numba compile everything
the command calls, as on a fresh clone; without it the cache beside the source answers and little is compiled.
Prints the command's wall time, then the top-level compilations (what a Python call compiled, its callees
included) and the nested ones (a callee compiled within them), longest first. Nothing here is used by the
package.
"""
from __future__ import annotations

import sys
import time

import numba.core.event as event


class _CompileTimes(event.Listener):
    def __init__(self):
        self.open, self.records = [], []  # records: (seconds, depth, name)

    def on_start(self, e):
        self.open.append(time.perf_counter())

    def on_end(self, e):
        start = self.open.pop()
        function = getattr((e.data or {}).get("dispatcher"), "py_func", None)
        name = f"{function.__module__}.{function.__qualname__}" if function else str(e.data)[:60]
        self.records.append((time.perf_counter() - start, len(self.open), name))


def main():
    times = _CompileTimes()
    event.register("numba:compile", times)
    start = time.perf_counter()
    from drakevs.cli import main as drakevs_main
    try:
        drakevs_main(sys.argv[1:])
    except SystemExit:
        pass
    print(f"the command: {time.perf_counter() - start:.1f} s")
    top = sorted((r for r in times.records if r[1] == 0), reverse=True)
    print(f"top-level compilations: {len(top)}, {sum(r[0] for r in top):.1f} s in all")
    for seconds, _, name in top[:15]:
        print(f"{seconds:7.1f} s  {name}")
    print("nested, longest first:")
    for seconds, depth, name in sorted((r for r in times.records if r[1] > 0), reverse=True)[:15]:
        print(f"{seconds:7.1f} s  depth {depth}  {name}")


if __name__ == "__main__":
    main()
