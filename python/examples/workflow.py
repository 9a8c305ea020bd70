"""The morphface workflow from Python, on the data bundled with the project:
register real scans, build a model from registered faces, fit a partial scan.

    python python/examples/workflow.py [OUT_DIR]
"""

import sys
from pathlib import Path

import numpy as np

import morphface

ROOT = Path(__file__).resolve().parents[2]
SCANS = ROOT / "data" / "scans"
out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/python")
out.mkdir(parents=True, exist_ok=True)

# 1. Load a scan and register the built-in template (ICT face, with its
#    shape prior) onto it. Landmarks: (68, 3) in the scan's units, NaN rows
#    for missing ones; pass None to find them in the scan.
scan = morphface.Mesh.load(SCANS / "james" / "james.obj")
lm = np.loadtxt(SCANS / "james" / "james_landmarks_ibug68.txt")
r = morphface.register(scan, lm, progress=lambda f: print(f"\r  {100 * f:3.0f} %", end="") or True)
print(f"\nJames: {r.corresponded.sum()} of {r.mesh.vertex_count} vertices corresponded, "
      f"point-to-surface {r.metrics['point_to_surface_percent_iod']:.2f} % IOD, {r.timings['total']:.2f} s")
r.mesh.save(out / "james_registered.ply")

# Without landmarks: the face, its unit and pose are found in the scan.
target = morphface.register(SCANS / "nricp" / "faceTarget.ply")
print(f"faceTarget (no landmarks): detection score {target.detection['score']:.2f}")

# 2. Build a model from a folder of registered faces (in a study: the
#    registrations of your scans, named PERSON_EXPRESSION.ply). Here the
#    folder is filled first with faces made from the template by smooth
#    personal and expression changes: four people, two expressions each.
templ = morphface.Template.ict()
folder = out / "faces"
folder.mkdir(exist_ok=True)
rng = np.random.default_rng(0)
base = templ.mesh.vertices
for person in range(4):
    neutral = base + 0.3 * np.sin(base @ rng.normal(size=(3, 3)) * 0.1)
    smile = neutral + 0.2 * np.cos(base @ rng.normal(size=(3, 3)) * 0.1)
    for expression, vertices in (("neutral", neutral), ("smile", smile)):
        morphface.Mesh(vertices, templ.mesh.triangles).save(folder / f"person{person}_{expression}.ply")

files = sorted(folder.glob("*.ply"))
faces = [morphface.Mesh.load(f) for f in files]
ids = [f.stem.split("_")[0] for f in files]
exprs = [f.stem.split("_")[1] for f in files]
model = morphface.Model.build(faces, ids, exprs, templ.mesh.triangles, templ.landmarks,
                              identity_components=3, expression_components=1)
model.save(out / "model.npz")
print(f"{model} from {len(files)} files in {folder}")

# 3. Fit a partial scan: only the front half of a face is seen; the model
#    completes the rest, with larger uncertainty where nothing was seen.
face = model.sample(identity=[1.0, -0.5, 0.2], expression=[0.8]).vertices
seen = np.flatnonzero(face[:, 2] > np.median(face[:, 2]))
fit = model.reconstruct(face, seen, noise_sd=0.01)
hidden = np.setdiff1d(np.arange(len(face)), seen)
print(f"reconstruction from {len(seen)} vertices: error on the hidden ones "
      f"{np.linalg.norm(fit.mesh.vertices[hidden] - face[hidden], axis=1).mean():.2e}, "
      f"posterior sd {fit.vertex_sd[seen].mean():.2e} seen, {fit.vertex_sd[hidden].mean():.2e} hidden")
fit.mesh.save(out / "reconstructed.ply")
