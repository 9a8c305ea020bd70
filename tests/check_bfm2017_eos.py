"""Opens a model exported by `morphface export-model --format bfm2017-h5` as
eos does in its BFM 2017 conversion recipe (shape, expression and colour PCA
models from the file's groups, then one MorphableModel), draws the face for
given coefficients and compares it with morphface's own instance.

    python check_bfm2017_eos.py MODEL.h5 COEFFICIENTS.txt EXPECTED.txt [COLOURS.txt]

COEFFICIENTS.txt: the identity, the expression and (optionally) the colour
coefficients (standard deviations), one line each; EXPECTED.txt: one `x y z`
per vertex; COLOURS.txt: morphface's colour for them, one `r g b` per vertex
in [0, 1].
"""

import sys

import eos
import h5py
import numpy as np

path, coefficients, expected = sys.argv[1:4]
expected_colours = np.loadtxt(sys.argv[4]) if len(sys.argv) > 4 else None
with open(coefficients) as f:
    lines = f.read().splitlines() + ["", ""]
    identity, expression, colour = ([float(x) for x in line.split()] for line in lines[:3])
expected = np.loadtxt(expected)


def pca_model(h, group):
    m = h[f"{group}/model"]
    cells = np.array(h[f"{group}/representer/cells"]).T.tolist()
    return eos.morphablemodel.PcaModel(
        np.array(m["mean"], dtype=np.float32),
        np.array(m["pcaBasis"], dtype=np.float32),
        np.array(m["pcaVariance"], dtype=np.float32),
        cells,
    )


with h5py.File(path, "r") as h:
    shape, expr, color = (pca_model(h, g) for g in ("shape", "expression", "color"))
model = eos.morphablemodel.MorphableModel(shape, expr, color)
mesh = model.draw_sample(identity, expression, colour)
vertices = np.array(mesh.vertices, dtype=np.float64)
assert vertices.shape == expected.shape, (vertices.shape, expected.shape)
scale = np.abs(expected).max()
worst = np.abs(vertices - expected).max()
colours = np.array(mesh.colors, dtype=np.float64)
print(f"eos {len(vertices)} vertices, largest difference from morphface {worst:.2e} (face size {scale:.1f}); "
      f"colour model: {color.get_num_principal_components()} components, colours in "
      f"[{colours.min():.2f}, {colours.max():.2f}]")
assert worst < 1e-5 * scale, worst
assert colours.shape == vertices.shape
if expected_colours is None:
    # The grey stand-in of a model without colour.
    assert np.all((colours >= 0) & (colours <= 1))
else:
    # eos clamps nothing; morphface's instance is unclamped too.
    worst_colour = np.abs(colours - expected_colours).max()
    print(f"eos colours: largest difference from morphface {worst_colour:.2e}")
    assert worst_colour < 1e-5, worst_colour
