"""Registration on a facebench suite (shared/facebench, a simulator and scorer
independent of this project): morphface and, optionally, trimesh's
`nricp_amberg` on the same cases in the same run, scored by facebench's own
`suite_eval.py` against the ground truth.

    python benches/facebench_suite.py --binary target/release/morphface \
        --suite /tmp/facebench-dev --work build/bench-facebench \
        [--facebench ../shared/facebench] [--peer-trimesh] [--jobs 1] \
        [--label NAME] [--no-landmarks | --shown-landmarks] \
        [-- extra morphface register arguments]

morphface reads only each case's scan.ply and scan_landmarks.txt (the
built-in template and prior), as facebench's README allows.

facebench's scan_landmarks.txt lists all 68 landmarks, those on parts the
scan does not show too (a noisy copy of the true ones), which no annotator
could place. `--shown-landmarks` gives morphface only the landmarks within
max(5 mm, 3 sigma of the case's landmark noise) of the scan's surface (the
others `nan`), what a person marking the scan could see; the harness reads
the unit and the noise from params.json for this, morphface never does.

The table is facebench's (vis_mean: mean distance of the registered
vertices to their true positions over the vertices the scanner saw, mm),
with morphface's own wall time per case next to it. `--jobs 2` halves the
wall time of an accuracy run; times are only meaningful with `--jobs 1`.
Asserts nothing.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path


def shown_landmarks(binary, case_dir, out_dir):
    """Writes the case's scan landmarks to out_dir with those the scan does
    not show (farther than max(5 mm, 3 sigma) from its surface) set to nan;
    returns the path."""
    name = case_dir.name
    params = json.loads((case_dir / "params.json").read_text())
    reach = max(5.0, 3.0 * params["landmarks"]["sigma_mm"]) / params["mm_per_unit"]
    given = case_dir / "scan_landmarks.txt"
    closest = out_dir / f"{name}.landmark_distances.txt"
    subprocess.run([binary, "closest", "--mesh", str(case_dir / "scan.ply"), "--points", str(given),
                    "--out", str(closest)], check=True, capture_output=True)
    points = [ln.strip() for ln in given.read_text().splitlines() if ln.strip()]
    hits = [ln for ln in closest.read_text().splitlines() if ln.strip()]
    assert len(points) == len(hits), f"{name}: {len(points)} landmarks, {len(hits)} closest points"
    # `<=` is false for nan: a missing landmark stays missing.
    rows = [p if float(h.split()[3]) <= reach else "nan nan nan" for p, h in zip(points, hits)]
    path = out_dir / f"{name}.shown_landmarks.txt"
    path.write_text("\n".join(rows) + "\n")
    return path


def register(binary, case_dir, out_dir, extra, landmarks=True, shown=False):
    name = case_dir.name
    out = out_dir / f"{name}.ply"
    report = out_dir / f"{name}.json"
    points = shown_landmarks(binary, case_dir, out_dir) if shown else case_dir / "scan_landmarks.txt"
    given = ["--scan-landmarks", str(points)] if landmarks else []
    t0 = time.time()
    p = subprocess.run(
        [binary, "register", "--scan", str(case_dir / "scan.ply"), *given,
         "--out", str(out), "--report", str(report), *extra],
        capture_output=True, text=True)
    wall = time.time() - t0
    if p.returncode != 0:
        print(f"{name}: morphface failed: {p.stderr.strip()}", file=sys.stderr)
        return name, None, wall
    return name, json.loads(report.read_text()), wall


def seconds(rep):
    """Registration time, landmark detection included (the registration's
    total holds it since it has a `detection` timing)."""
    t = rep["timings"]
    return t["total"] if "detection" in t else t["total"] + (rep.get("detection") or {}).get("seconds", 0.0)


def peer_trimesh(python, facebench, case_dir, out_dir, template_dir):
    name = case_dir.name
    t0 = time.time()
    p = subprocess.run(
        [python, str(facebench / "peer_trimesh.py"), "--case", str(case_dir), "--template",
         str(template_dir / "template.ply"), "--template-landmarks", str(template_dir / "template_landmarks.txt"),
         "--out", str(out_dir / f"{name}.ply")], capture_output=True, text=True)
    if p.returncode != 0:
        print(f"{name}: trimesh failed: {p.stderr.strip()[-500:]}", file=sys.stderr)
    return name, time.time() - t0


def score(python, facebench, suite, rdir):
    js = rdir / "suite_eval.json"
    p = subprocess.run([python, str(facebench / "suite_eval.py"), "--suite", str(suite), "--registered-dir",
                        str(rdir), "--json", str(js)], capture_output=True, text=True)
    if not js.exists():
        sys.exit(f"suite_eval failed: {p.stdout}\n{p.stderr}")
    return json.loads(js.read_text())["cases"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--binary", required=True)
    ap.add_argument("--suite", required=True, type=Path)
    ap.add_argument("--work", required=True, type=Path)
    ap.add_argument("--facebench", type=Path, default=Path(__file__).resolve().parent.parent.parent / "shared/facebench")
    ap.add_argument("--python", default=os.environ.get("FACEBENCH_VENV", "/tmp/facebench-venv") + "/bin/python")
    ap.add_argument("--peer-trimesh", action="store_true")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--label", default="morphface")
    ap.add_argument("--no-landmarks", action="store_true",
                    help="register without the scan's landmarks (they are detected; facebench's stay for scoring)")
    ap.add_argument("--shown-landmarks", action="store_true",
                    help="give only the landmarks within max(5 mm, 3 sigma) of the scan's surface, the others nan")
    ap.add_argument("extra", nargs="*", help="extra arguments for morphface register (after --)")
    a = ap.parse_args()
    if a.shown_landmarks and a.no_landmarks:
        ap.error("--shown-landmarks gives landmarks; --no-landmarks gives none")
    cases = [ln.strip() for ln in open(a.suite / "cases.txt") if ln.strip()]
    ours = a.work / a.label
    ours.mkdir(parents=True, exist_ok=True)
    with ThreadPoolExecutor(a.jobs) as pool:
        runs = list(pool.map(lambda c: register(a.binary, a.suite / c, ours, a.extra, not a.no_landmarks,
                                                   a.shown_landmarks), cases))
    reports = {name: (rep, wall) for name, rep, wall in runs}
    scores = score(a.python, a.facebench, a.suite, ours)
    peer_scores, peer_times = {}, {}
    if a.peer_trimesh:
        theirs = a.work / "trimesh"
        theirs.mkdir(parents=True, exist_ok=True)
        with ThreadPoolExecutor(a.jobs) as pool:
            peer_times = dict(pool.map(
                lambda c: peer_trimesh(a.python, a.facebench, a.suite / c, theirs, a.suite / "template"), cases))
        peer_scores = score(a.python, a.facebench, a.suite, theirs)

    def vis(s, c):
        return s[c]["corr_visible"]["mm"]["mean"] if c in s else float("nan")

    head = f"{'case':30s} {'vis_mean':>8s} {'vis_p95':>8s} {'hid_mean':>8s} {'lmk':>6s} {'flip':>5s} {'time_s':>7s}"
    if a.peer_trimesh:
        head += f" | {'trimesh':>8s} {'flip':>5s} {'time_s':>7s}"
    print(head)
    for c in cases:
        rep, wall = reports[c]
        s = scores.get(c)
        if s is None:
            print(f"{c:30s} FAILED")
            continue
        row = (f"{c:30s} {vis(scores, c):8.3f} {s['corr_visible']['mm']['p95']:8.3f} "
               f"{s['corr_hidden']['mm']['mean'] or float('nan'):8.3f} {s['landmarks']['mm']['mean']:6.2f} "
               f"{s['sanity']['flipped_triangles']:5d} {seconds(rep) if rep else wall:7.2f}")
        if a.peer_trimesh:
            ps = peer_scores.get(c)
            row += (f" | {vis(peer_scores, c):8.3f} {ps['sanity']['flipped_triangles'] if ps else -1:5d}"
                    f" {peer_times.get(c, float('nan')):7.1f}")
        print(row)
    done = [c for c in cases if c in scores]
    times = [seconds(reports[c][0]) for c in done if reports[c][0]]
    mean = statistics.mean(vis(scores, c) for c in done)
    line = (f"{'MEAN (' + str(len(done)) + ' cases)':30s} {mean:8.3f}   max {max(vis(scores, c) for c in done):.3f}"
            f"   median time {statistics.median(times):.2f} s   flipped {sum(scores[c]['sanity']['flipped_triangles'] for c in done)}")
    print(line)
    if a.shown_landmarks:
        rows = [ln for c in cases for ln in (ours / f"{c}.shown_landmarks.txt").read_text().splitlines()]
        kept = sum("nan" not in ln for ln in rows)
        print(f"landmarks given: {kept} of {len(rows)}, those within reach of the scan's surface")
    if a.peer_trimesh and peer_scores:
        pm = statistics.mean(vis(peer_scores, c) for c in peer_scores)
        print(f"{'trimesh nricp_amberg':30s} {pm:8.3f}   median time {statistics.median(peer_times.values()):.1f} s")
    # Per-region figures of facebench, averaged over the suite.
    regions = ["corr_visible", "corr_face_visible", "corr_face", "corr_hidden", "corr_all"]
    print("suite means (mm): " + ", ".join(
        f"{r} {statistics.mean(scores[c][r]['mm']['mean'] for c in done if scores[c][r]['mm']['mean'] is not None):.3f}"
        for r in regions))
    summary = {"label": a.label, "extra": a.extra, "mean_vis": mean, "median_time": statistics.median(times),
               "cases": {c: {"vis_mean": vis(scores, c), "time": reports[c][0]["timings"] if reports[c][0] else None}
                         for c in done}}
    (a.work / f"{a.label}.summary.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
