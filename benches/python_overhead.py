"""Python-side overhead: the same registration through the morphface
package and through the morphface program, timed alternately in one run,
plus the cost of moving a scan's arrays in and out.

    python benches/python_overhead.py --cli target/release/morphface [--repeats 5]

Prints figures; asserts nothing (./run bench).
"""

import argparse
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import morphface

ROOT = Path(__file__).resolve().parents[1]
SCAN = ROOT / "data" / "scans" / "james" / "james.obj"
LANDMARKS = ROOT / "data" / "scans" / "james" / "james_landmarks_ibug68.txt"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cli", required=True)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    cli, py = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.ply"
        for _ in range(args.repeats):
            t = time.perf_counter()
            subprocess.run([args.cli, "register", "--scan", SCAN, "--scan-landmarks", LANDMARKS, "--out", out],
                           check=True, capture_output=True)
            cli.append(time.perf_counter() - t)
            t = time.perf_counter()
            scan = morphface.Mesh.load(SCAN)
            r = morphface.register(scan, np.loadtxt(LANDMARKS))
            r.mesh.save(out)
            py.append(time.perf_counter() - t)
    c, p = statistics.median(cli), statistics.median(py)
    print(f"register James (load, register, save), median of {args.repeats}, alternated:")
    print(f"  morphface program  {c:.3f} s")
    print(f"  Python package     {p:.3f} s   ({100 * (p / c - 1):+.1f} % against the program)")
    # Arrays in and out: a 1M-vertex mesh (the only copies are into and out of the library's mesh).
    v = np.random.default_rng(1).normal(size=(1_000_000, 3))
    f = np.random.default_rng(2).integers(0, len(v), size=(2_000_000, 3))
    t = time.perf_counter()
    m = morphface.Mesh(v, f)
    t_in = time.perf_counter() - t
    t = time.perf_counter()
    _ = m.vertices, m.triangles
    t_out = time.perf_counter() - t
    t = time.perf_counter()
    _ = v.copy(), f.copy()
    t_copy = time.perf_counter() - t
    print(f"1M vertices + 2M triangles: into a Mesh {t_in * 1e3:.0f} ms (checked, one copy), "
          f"out as arrays {t_out * 1e3:.0f} ms, a plain numpy copy of both {t_copy * 1e3:.0f} ms")


if __name__ == "__main__":
    main()
