"""Model-building benchmark: `morphface build-model` against scikit-learn's
PCA and numpy's SVD on the same faces, in the same run.

Training sets come from `morphface synth-faces` (ICT identities with personal
detail, 7 expressions each, 9,409 vertices): 700 faces (100 people, the
paper's training-set size) and 5,005 faces (715 people) read from disk. For
each set: morphface's build time and peak memory (the child process's
maximum resident set), and, on the same data loaded into numpy, the time and
peak memory of sklearn.decomposition.PCA (40 components, full and
randomized solvers) and numpy.linalg.svd, for the identity PCA (neutral
faces) and the expression PCA (offsets from each person's neutral face).
The leading variances are compared. Then one 80-coefficient fit (40 + 40)
by `morphface fit`, next to numpy solving the same regularised least
squares. Prints a table; asserts nothing.

    python benches/model_vs_sklearn.py MORPHFACE_BINARY ICT_NPZ WORKDIR
"""

import csv
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from sklearn.decomposition import PCA


def read_ply_vertices(path):
    """Vertices of a binary little-endian PLY with float x y z first."""
    data = Path(path).read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    n = int(header.split("element vertex ")[1].split()[0])
    props = [l.split()[1] for l in header.splitlines() if l.startswith("property ") and "list" not in l][:3]
    dtype = np.float32 if props[0] == "float" else np.float64
    return np.frombuffer(data, dtype=dtype, count=3 * n, offset=end).astype(np.float64).reshape(n, 3)


def run_measured(args):
    """Runs a child; returns (wall seconds, peak RSS in MiB, stdout)."""
    t0 = time.time()
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.time() - t0
    out, err = p.stdout.read(), p.stderr.read()
    if status != 0:
        raise RuntimeError(f"{' '.join(map(str, args))} failed: {err.decode()}")
    return wall, usage.ru_maxrss / 1024, out.decode()


def peak_mib():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def load_set(manifest):
    rows = list(csv.DictReader(open(manifest)))
    base = Path(manifest).parent
    faces = {}
    for r in rows:
        faces[(r["identity"], r["expression"])] = read_ply_vertices(base / r["mesh"]).reshape(-1)
    people = sorted({r["identity"] for r in rows})
    neutral = np.stack([faces[(p, "neutral")] for p in people])
    offsets = np.stack([faces[(r["identity"], r["expression"])] - faces[(r["identity"], "neutral")]
                        for r in rows if r["expression"] != "neutral"])
    return neutral, offsets


def timed(f):
    t0 = time.time()
    r = f()
    return time.time() - t0, r


def main():
    binary, npz, work = sys.argv[1], sys.argv[2], Path(sys.argv[3])
    work.mkdir(parents=True, exist_ok=True)
    results = []
    for people in (100, 715):
        d = work / f"set{people}"
        if not (d / "train.csv").exists():
            subprocess.run([binary, "synth-faces", "--model", npz, "--out", str(d), "--identities", str(people)],
                           check=True, capture_output=True)
        faces = people * 7
        model = d / "model.npz"
        row = {"faces": faces}
        # auto: in memory (exact up to 2,000 samples, randomized beyond); with
        # a 64 MiB budget the faces stream from disk, a few passes per PCA.
        variants = [("auto", [])] + ([("streamed", ["--method", "randomized", "--memory-budget-mib", "64"])]
                                     if people > 100 else [])
        builds = {}
        for name, extra in variants:
            path = d / f"model_{name}.npz"
            wall, rss, out = run_measured([binary, "build-model", "--manifest", str(d / "train.csv"), "--out", str(path),
                                           "--json", *extra])
            report = json.loads(out)
            builds[name] = np.load(path)
            row[f"morphface_{name}"] = (wall, rss, f"{report['method']}, {report['passes']} passes")
        model = d / "model_auto.npz"
        before = peak_mib()
        t_load, (neutral, offsets) = timed(lambda: load_set(d / "train.csv"))
        row["numpy_load"] = t_load
        k = 40
        t_full, pca_id = timed(lambda: PCA(n_components=k, svd_solver="full").fit(neutral))
        t_full_e, pca_ex = timed(lambda: PCA(n_components=k, svd_solver="full").fit(offsets))
        t_rand, _ = timed(lambda: PCA(n_components=k, svd_solver="randomized", random_state=0).fit(neutral))
        t_rand_e, _ = timed(lambda: PCA(n_components=k, svd_solver="randomized", random_state=0).fit(offsets))
        t_svd, _ = timed(lambda: np.linalg.svd(neutral - neutral.mean(0), full_matrices=False))
        t_svd_e, _ = timed(lambda: np.linalg.svd(offsets, full_matrices=False))
        row["sklearn_full"] = t_full + t_full_e
        row["sklearn_randomized"] = t_rand + t_rand_e
        row["numpy_svd"] = t_svd + t_svd_e
        row["python_peak"] = peak_mib() - before
        # The same PCAs (identity centred at the mean face; expression here too, for sklearn's sake,
        # so only the identity variances compare directly).
        ki = min(k, len(pca_id.explained_variance_))
        row["variance_rel_diff"] = {
            name: np.abs(b["identity_variance"][:ki] - pca_id.explained_variance_[:ki]).max()
            / pca_id.explained_variance_[ki - 1] for name, b in builds.items()}
        results.append(row)
        print(f"{faces} faces: " + ", ".join(f"{key} {value}" for key, value in row.items() if key != "faces"), flush=True)

    # One 80-coefficient fit on the 5,005-face model: 40 identity + 40 expression components.
    d = work / "set715"
    held = work / "held"
    if not (held / "train.csv").exists():
        subprocess.run([binary, "synth-faces", "--model", npz, "--out", str(held), "--identities", "1",
                        "--first-identity", "9000", "--expressions", "happy"], check=True, capture_output=True)
    mesh = held / "faces/p09000_happy.ply"
    report = work / "fit.json"
    fits = []
    for _ in range(3):
        run_measured([binary, "fit", "--model", str(d / "model_auto.npz"), "--mesh", str(mesh), "--out", str(work / "fit.ply"),
                      "--report", str(report), "--identity-components", "40", "--expression-components", "40"])
        fits.append(json.loads(report.read_text()))
    ours_fit = min(f["fit_seconds"] for f in fits)
    r = fits[-1]
    m = np.load(d / "model_auto.npz")
    y = read_ply_vertices(mesh).reshape(-1)

    def numpy_fit():
        a = np.concatenate([m["identity_basis"][:40].reshape(40, -1).T * np.sqrt(m["identity_variance"][:40]),
                            m["expression_basis"][:40].reshape(40, -1).T * np.sqrt(m["expression_variance"][:40])],
                           axis=1).astype(np.float64)
        mean = m["mean"].reshape(-1) + m["expression_mean"].reshape(-1)
        s2 = r["noise_sd"] ** 2
        normal = a.T @ a / s2 + np.eye(a.shape[1])
        alpha = np.linalg.solve(normal, a.T @ (y - mean) / s2)
        cov = np.linalg.inv(normal)
        sd = np.sqrt(np.einsum("ij,jk,ik->i", a, cov, a).reshape(-1, 3).sum(1))
        return alpha, sd

    t_np = min(timed(numpy_fit)[0] for _ in range(3))
    alpha, _ = numpy_fit()
    ours_alpha = np.array(r["coefficients"]["identity"] + r["coefficients"]["expression"])
    print("\nset           sklearn PCA full | randomized | numpy SVD (s), on faces already in memory")
    for row in results:
        ours = "; ".join(f"{k[10:]} {v[0]:.2f} s, peak {v[1]:.0f} MiB ({v[2]}), faces read from disk included"
                         for k, v in row.items() if k.startswith("morphface_"))
        diffs = ", ".join(f"{n} {v:.1e}" for n, v in row["variance_rel_diff"].items())
        print(f"{row['faces']:>5} faces   {row['sklearn_full']:8.2f} | {row['sklearn_randomized']:8.2f} | {row['numpy_svd']:8.2f}"
              f"   python peak {row['python_peak']:.0f} MiB")
        print(f"{'':<13} morphface: {ours}")
        print(f"{'':<13} identity variances against sklearn's full PCA (largest difference / 40th variance): {diffs}")
        print(f"{'':<13} (numpy also spent {row['numpy_load']:.1f} s loading the faces, not counted above)")
    print(f"\none 80-coefficient fit (40 + 40, all 9,409 vertices, posterior included): morphface {1000 * ours_fit:.1f} ms, "
          f"numpy {1000 * t_np:.1f} ms; coefficients differ by {np.abs(alpha - ours_alpha).max():.1e}")


if __name__ == "__main__":
    main()
