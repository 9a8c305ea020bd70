"""Registration benchmark: morphface against trimesh's nricp_amberg on the
same simulated scans, measured in the same run.

For each case, `morphface synth` makes a scan with ground truth; both
methods start from the ICT template and the scan's 68 (noisy) landmarks:
morphface through `morphface register`, trimesh through
`trimesh.registration.nricp_amberg` on the template moved onto the scan by
the landmark similarity (Umeyama), with the same landmarks. Accuracy is the
mean distance of each registered template vertex from its true position,
over the vertices the scanner saw, in mm. Prints a table; asserts nothing.

    python benches/registration_vs_trimesh.py MORPHFACE_BINARY ICT_NPZ WORKDIR
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import trimesh


def read_ply(path):
    m = trimesh.load(path, process=False)
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces)


def umeyama(src, dst):
    """Similarity (s, R, t) with dst ≈ s R src + t."""
    ms, md = src.mean(0), dst.mean(0)
    a, b = src - ms, dst - md
    u, d, vt = np.linalg.svd(b.T @ a / len(src))
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1
    r = u @ s @ vt
    scale = np.trace(np.diag(d) @ s) / (a**2).sum(1).mean()
    return scale, r, md - scale * r @ ms


CASES = [
    ("neutral-1view-mm", "--expression neutral"),
    ("happy-2view-m", "--expression happy --views 2 --resolution-mm 0.7 --unit m"),
    ("surprise-hand-cm", "--expression surprise --occluder hand --outliers 0.02 --unit cm"),
    ("fear-crop-mm", "--expression fear --crop-mm 85"),
]
PER_MM = {"mm": 1.0, "cm": 0.1, "m": 0.001}


def main():
    binary, npz, work = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    work.mkdir(parents=True, exist_ok=True)
    root = Path(__file__).resolve().parent.parent
    template_v, template_f = read_ply(root / "data/template/ict_neutral.ply")
    template_lm = np.loadtxt(root / "data/template/ict_neutral_landmarks.txt", dtype=int)
    rows = []
    for seed, (name, args) in enumerate(CASES, start=1):
        case = work / name
        subprocess.run([binary, "synth", "--model", npz, "--out", str(case), "--seed", str(seed), *args.split()],
                       check=True, capture_output=True)
        unit = args.split("--unit ")[1].split()[0] if "--unit" in args else "mm"
        per_mm = PER_MM[unit]
        truth, _ = read_ply(case / "truth.ply")
        visible = np.loadtxt(case / "visible.txt", dtype=int)
        landmarks = np.loadtxt(case / "landmarks.txt")
        scan_v, scan_f = read_ply(case / "scan.ply")

        def err(v):
            return np.linalg.norm(v[visible] - truth[visible], axis=1).mean() / per_mm

        t0 = time.time()
        subprocess.run([binary, "register", "--scan", str(case / "scan.ply"), "--scan-landmarks", str(case / "landmarks.txt"),
                        "--out", str(case / "morphface.ply"), "--report", str(case / "report.json")],
                       check=True, capture_output=True)
        ours_time = time.time() - t0
        report = json.loads((case / "report.json").read_text())
        ours, _ = read_ply(case / "morphface.ply")

        s, r, t = umeyama(template_v[template_lm], landmarks)
        aligned = (s * (r @ template_v.T)).T + t
        source = trimesh.Trimesh(aligned, template_f, process=False)
        target = trimesh.Trimesh(scan_v, scan_f, process=False)
        t0 = time.time()
        result = trimesh.registration.nricp_amberg(source, target, source_landmarks=template_lm,
                                                   target_positions=landmarks)
        theirs_time = time.time() - t0
        rows.append((name, len(scan_v), err(aligned), err(ours), ours_time, report["timings"], err(result), theirs_time))
        print(f"{name}: similarity {err(aligned):.2f} mm | morphface {err(ours):.2f} mm in {ours_time:.2f} s | "
              f"trimesh nricp_amberg {err(result):.2f} mm in {theirs_time:.1f} s", flush=True)

    print("\ncase                 scan vertices  similarity  morphface (mm, s)   trimesh (mm, s)   speed-up")
    for name, nv, sim, e, t, timings, e2, t2 in rows:
        print(f"{name:<20} {nv:>13}  {sim:8.2f}    {e:6.2f} {t:7.2f}     {e2:6.2f} {t2:7.1f}    {t2 / t:6.1f}x")
        split = ", ".join(f"{k} {v:.2f}" for k, v in timings.items() if k != "total")
        print(f"{'':<20} morphface time split (s): {split}")
    n = len(rows)
    print(f"\nmean: morphface {sum(r[3] for r in rows) / n:.2f} mm, trimesh {sum(r[6] for r in rows) / n:.2f} mm; "
          f"median time morphface {sorted(r[4] for r in rows)[n // 2]:.2f} s, trimesh {sorted(r[7] for r in rows)[n // 2]:.1f} s")


if __name__ == "__main__":
    main()
