"""Checks with h5py that a model exported by `morphface export-model --format
bfm2017-h5` has the Basel Face Model 2017 / statismo layout.

    python check_bfm2017_h5.py MODEL.h5 VERTICES TRIANGLES K_IDENTITY K_EXPRESSION
"""

import sys

import h5py
import numpy as np

path, n, f, kid, kex = sys.argv[1], *map(int, sys.argv[2:6])
with h5py.File(path, "r") as h:
    for group, k in (("shape", kid), ("expression", kex)):
        m = h[f"{group}/model"]
        assert m["mean"].shape == (3 * n,), m["mean"].shape
        assert m["pcaBasis"].shape == (3 * n, k), m["pcaBasis"].shape
        assert m["pcaVariance"].shape == (k,), m["pcaVariance"].shape
        assert m["noiseVariance"].shape in ((), (1,)), m["noiseVariance"].shape
        basis = m["pcaBasis"][()].astype(np.float64)
        gram = basis.T @ basis
        off = np.abs(gram - np.eye(k)).max()
        assert off < 1e-5, f"{group}: pcaBasis is not orthonormal ({off})"
        assert np.all(np.diff(m["pcaVariance"][()]) <= 1e-6 * m["pcaVariance"][0] + 1e-12), "variances not descending"
        r = h[f"{group}/representer"]
        assert r["points"].shape == (3, n), r["points"].shape
        assert r["cells"].shape == (3, f), r["cells"].shape
        assert r["cells"][()].max() < n
        print(f"{group}: mean {m['mean'].shape}, pcaBasis {m['pcaBasis'].shape} (orthonormal to {off:.1e}), "
              f"pcaVariance {m['pcaVariance'].shape}, points {r['points'].shape}, cells {r['cells'].shape}")
    # The colour model every BFM 2017 reader opens: RGB in [0, 1], here with no components.
    c = h["color/model"]
    assert c["mean"].shape == (3 * n,) and c["pcaBasis"].shape[0] == 3 * n, (c["mean"].shape, c["pcaBasis"].shape)
    assert c["pcaVariance"].shape == (c["pcaBasis"].shape[1],)
    assert np.all((c["mean"][()] >= 0) & (c["mean"][()] <= 1)), "colour outside [0, 1]"
    assert h["color/representer"].attrs["colorspace"] == "RGB"
    print(f"color: mean {c['mean'].shape}, pcaBasis {c['pcaBasis'].shape}")
    assert np.allclose(h["shape/representer/points"][()].T.reshape(-1), h["shape/model/mean"][()], atol=1e-5)
    print("version", int(h["version/majorVersion"][()]), int(h["version/minorVersion"][()]))
    assert (int(h["version/majorVersion"][()]), int(h["version/minorVersion"][()])) == (0, 9)
