"""pye57 peer for asbuilt-bench: reads every scan of an E57 file REPS times (cartesian XYZ,
transformed, invalid points dropped, and intensity, colour and row/column where the file has
them, as asbuilt's reader loads them), JSON on the last stdout line.

  pye57_read.py FILE REPS
seconds = the whole loop; times = each read (open + all scans).
"""
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _measure import emit, timed  # noqa: E402

import pye57  # noqa: E402


def read_all(path):
    e = pye57.E57(path)
    n = 0
    for i in range(e.scan_count):
        d = e.read_scan(i, intensity=True, colors=True, row_column=True, ignore_missing_fields=True)
        n += len(d["cartesianX"])
    return n


def main(argv):
    path, reps = argv[0], int(argv[1]) if len(argv) > 1 else 1
    times = []
    n = 0

    def loop():
        nonlocal n
        for _ in range(reps):
            t = time.perf_counter()
            n = read_all(path)
            times.append(time.perf_counter() - t)

    _, m = timed(loop)
    m.update({"peer": "pye57", "points": n, "times": times})
    emit(m)


if __name__ == "__main__":
    main(sys.argv[1:])
