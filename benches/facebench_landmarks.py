"""Landmark detection on a facebench suite: `morphface landmarks` on each
case's scan alone (no landmarks given), scored against the true landmark
vertices (the case's gt.ply at the template's 68 landmark vertices), over
the landmarks the detector reports as seen, in mm.

    python benches/facebench_landmarks.py --binary target/release/morphface --suite SUITE [--work DIR]

Needs numpy and trimesh (facebench's venv has both).
"""

import argparse
import json
import pathlib
import subprocess

import numpy as np
import trimesh

ap = argparse.ArgumentParser()
ap.add_argument("--binary", required=True)
ap.add_argument("--suite", required=True, type=pathlib.Path)
ap.add_argument("--work", default="/tmp/facebench-landmarks", type=pathlib.Path)
a = ap.parse_args()
template_landmarks = np.loadtxt(a.suite / "template" / "template_landmarks.txt", dtype=int)
errors = []
print(f"{'case':32s} {'mean_mm':>8s} seen")
for case in sorted(d for d in a.suite.iterdir() if (d / "scan.ply").exists()):
    mm_per_unit = json.loads((case / "params.json").read_text())["mm_per_unit"]
    out = a.work / case.name
    out.mkdir(parents=True, exist_ok=True)
    subprocess.run([a.binary, "landmarks", "--scan", str(case / "scan.ply"), "--out", str(out / "landmarks.txt")],
                   check=True, capture_output=True)
    detected = np.loadtxt(out / "landmarks.txt")
    truth = np.asarray(trimesh.load(case / "gt.ply", process=False).vertices)[template_landmarks]
    seen = np.isfinite(detected).all(axis=1)
    e = np.linalg.norm(detected[seen] - truth[seen], axis=1).mean() * mm_per_unit
    errors.append(e)
    print(f"{case.name:32s} {e:8.2f} {seen.sum():4d}")
print(f"MEAN ({len(errors)} cases) {np.mean(errors):.2f} mm, median case {np.median(errors):.2f} mm")
