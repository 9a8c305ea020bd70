"""The Python package against the command line and the C ABI (the same
results to the bit), its handling of bad input, and registrations from
several threads at once. Runs on the bundled data (data/scans, the built-in
template and prior) only.

Environment: MORPHFACE_CLI (the morphface program; default
target/release/morphface) and MORPHFACE_C_LIBRARY (libmorphface.so; the C
test is skipped without it).
"""

import ctypes
import os
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import morphface

ROOT = Path(__file__).resolve().parents[2]
SCANS = ROOT / "data" / "scans"
JAMES = SCANS / "james" / "james.obj"
JAMES_LANDMARKS = SCANS / "james" / "james_landmarks_ibug68.txt"
FLAME = SCANS / "flame-demo" / "scan.ply"
FLAME_LANDMARKS = SCANS / "flame-demo" / "scan_landmarks_ibug51.txt"
CLI = Path(os.environ.get("MORPHFACE_CLI", ROOT / "target" / "release" / "morphface"))


def landmarks_of(path):
    """A landmark file as the CLI reads it: x y z per line, `nan` allowed."""
    return np.loadtxt(path, dtype=np.float64, ndmin=2)


@pytest.fixture(scope="module")
def james():
    return morphface.Mesh.load(JAMES)


@pytest.fixture(scope="module")
def james_registered(james):
    return morphface.register(james, landmarks_of(JAMES_LANDMARKS))


def run_cli(*args):
    if not CLI.exists():
        pytest.skip(f"{CLI} not built (cargo build --release)")
    subprocess.run([str(CLI), *map(str, args)], check=True, capture_output=True)


# --- equal to the command line and the C ABI -------------------------------


def test_register_equals_the_command_line(tmp_path, james_registered):
    out, corr = tmp_path / "r.ply", tmp_path / "corr.txt"
    run_cli("register", "--scan", JAMES, "--scan-landmarks", JAMES_LANDMARKS, "--out", out, "--corresponded", corr)
    cli = morphface.Mesh.load(out)
    r = james_registered
    assert np.array_equal(cli.vertices, r.mesh.vertices), "the same mesh to the bit"
    assert np.array_equal(cli.triangles, r.mesh.triangles)
    assert np.array_equal(np.flatnonzero(r.corresponded), np.loadtxt(corr, dtype=np.int64))
    assert r.used_prior and r.mesh.vertex_count == 9409
    assert 0 < r.metrics["point_to_surface_percent_iod"] < 2.0
    assert r.timings["total"] > 0
    assert r.detection is None, "landmarks were given"


def test_51_landmarks_as_the_command_line_reads_them(tmp_path):
    out = tmp_path / "flame.ply"
    run_cli("register", "--scan", FLAME, "--scan-landmarks", FLAME_LANDMARKS, "--out", out)
    r = morphface.register(FLAME, landmarks_of(FLAME_LANDMARKS))
    assert np.array_equal(morphface.Mesh.load(out).vertices, r.mesh.vertices)


def test_register_equals_the_c_abi(james_registered):
    library = os.environ.get("MORPHFACE_C_LIBRARY")
    if not library:
        pytest.skip("MORPHFACE_C_LIBRARY not set (./run test sets it to the installed libmorphface.so)")
    c = ctypes.CDLL(library)

    class PointsView(ctypes.Structure):
        _fields_ = [
            ("data", ctypes.c_void_p),
            ("count", ctypes.c_size_t),
            ("point_stride", ctypes.c_size_t),
            ("coord_stride", ctypes.c_size_t),
            ("scalar_type", ctypes.c_int32),
        ]

    float64 = 2  # MF_SCALAR_FLOAT64
    handle = ctypes.c_void_p
    for name in ("mf_mesh_load", "mf_template_create_default", "mf_mesh_repair", "mf_register",
                 "mf_registration_get_mesh", "mf_mesh_get_counts", "mf_mesh_get_vertices"):
        getattr(c, name).restype = ctypes.c_int32
    scan, templ, reg, mesh = handle(), handle(), handle(), handle()
    assert c.mf_mesh_load(str(JAMES).encode(), ctypes.byref(scan)) == 0
    assert c.mf_mesh_repair(scan, None, None) == 0  # as the CLI and morphface.register do
    assert c.mf_template_create_default(ctypes.byref(templ)) == 0
    lm = np.ascontiguousarray(landmarks_of(JAMES_LANDMARKS))
    view = PointsView(lm.ctypes.data, len(lm), 24, 8, float64)
    c.mf_register.argtypes = [handle, handle, PointsView, ctypes.c_void_p, ctypes.POINTER(handle)]
    assert c.mf_register(templ, scan, view, None, ctypes.byref(reg)) == 0
    assert c.mf_registration_get_mesh(reg, ctypes.byref(mesh)) == 0
    n = ctypes.c_size_t()
    assert c.mf_mesh_get_counts(mesh, ctypes.byref(n), None) == 0
    out = np.zeros((n.value, 3))
    c.mf_mesh_get_vertices.argtypes = [handle, PointsView]
    assert c.mf_mesh_get_vertices(mesh, PointsView(out.ctypes.data, n.value, 24, 8, float64)) == 0
    for f, h in (("mf_mesh_destroy", mesh), ("mf_registration_destroy", reg), ("mf_template_destroy", templ),
                 ("mf_mesh_destroy", scan)):
        getattr(c, f)(h)
    assert np.array_equal(out, james_registered.mesh.vertices), "the same mesh to the bit"


def test_the_ict_mesh_as_a_template_gets_the_built_in_prior(james, james_registered):
    # prior="auto": a template with the ICT topology gets the ICT prior, so
    # the built-in mesh passed as a template gives the same registration.
    ict = morphface.Template.ict()
    again = morphface.Template(morphface.Mesh(ict.mesh.vertices, ict.mesh.triangles), ict.landmarks)
    assert np.array_equal(again.landmarks, ict.landmarks)
    r = morphface.register(james, landmarks_of(JAMES_LANDMARKS), template=again)
    assert r.used_prior and np.array_equal(r.mesh.vertices, james_registered.mesh.vertices)
    plain = morphface.register(james, landmarks_of(JAMES_LANDMARKS), template=again, prior="none")
    assert not plain.used_prior
    with pytest.raises(ValueError, match="landmarks"):
        morphface.Template(ict.mesh, np.array([0, 1, 10**6]))


def test_landmarks_equal_the_command_line(tmp_path):
    scan = SCANS / "nricp" / "faceTarget.ply"
    out = tmp_path / "l.txt"
    run_cli("landmarks", "--scan", scan, "--out", out)
    points, confidence = morphface.landmarks(scan)
    cli = np.loadtxt(out, ndmin=2)
    assert points.shape == (68, 3) and confidence.shape == (68,)
    assert np.array_equal(np.isnan(cli), np.isnan(points))
    shown = ~np.isnan(cli[:, 0])
    # The CLI writes text (shortest round-trip decimals): equal values.
    assert np.array_equal(cli[shown], points[shown])
    assert ((0 <= confidence) & (confidence <= 1)).all()


# --- meshes, models -------------------------------------------------------


def test_mesh_round_trip_and_trimesh(tmp_path, james):
    m = morphface.Mesh(james.vertices, james.triangles)
    assert m.vertex_count == james.vertex_count and m.triangle_count == james.triangle_count
    for ext in ("ply", "obj", "off"):
        m.save(tmp_path / f"m.{ext}")
        back = morphface.Mesh.load(tmp_path / f"m.{ext}")
        assert np.array_equal(back.triangles, m.triangles)
        assert np.allclose(back.vertices, m.vertices, rtol=0, atol=1e-12 * np.abs(m.vertices).max())
    assert np.array_equal(morphface.Mesh.load(tmp_path / "m.ply").vertices, m.vertices), "binary PLY is float64"
    trimesh = pytest.importorskip("trimesh")
    t = m.to_trimesh()
    assert isinstance(t, trimesh.Trimesh) and np.array_equal(t.vertices, m.vertices)
    assert np.array_equal(morphface.Mesh.from_trimesh(t).triangles, m.triangles)
    # A trimesh is a scan as good as a Mesh.
    r = morphface.register(t, landmarks_of(JAMES_LANDMARKS))
    assert r.mesh.vertex_count == 9409


def test_model_build_sample_fit_reconstruct(tmp_path):
    # Faces from the built-in template, moved by smooth fields: three
    # identities, each neutral and with one expression.
    templ = morphface.Template.ict()
    base = templ.mesh.vertices
    rng = np.random.default_rng(3)
    faces, ids, exprs = [], [], []
    for i in range(3):
        who = base + 0.3 * np.sin(base @ rng.normal(size=(3, 3)) * 0.1)
        faces += [who, who + 0.2 * np.cos(base @ rng.normal(size=(3, 3)) * 0.1)]
        ids += [f"p{i}", f"p{i}"]
        exprs += ["neutral", "smile"]
    model = morphface.Model.build(faces, ids, exprs, templ.mesh.triangles, templ.landmarks[templ.landmarks >= 0],
                                  identity_components=2, expression_components=2)
    assert (model.identity_components, model.expression_components) == (2, 2)
    model.save(tmp_path / "m.npz")
    again = morphface.Model.load(tmp_path / "m.npz")
    assert np.array_equal(again.identity_sd, model.identity_sd)
    # BFM 2017 / statismo, by the extension (HDF5 is compiled into the wheel).
    model.save(tmp_path / "m.h5")
    assert (tmp_path / "m.h5").read_bytes()[:8] == b"\x89HDF\r\n\x1a\n"
    from_h5 = morphface.Model.load(tmp_path / "m.h5")
    assert np.allclose(from_h5.identity_sd, model.identity_sd, rtol=1e-6)
    assert np.allclose(from_h5.sample(identity=[1.0, -0.5]).vertices, model.sample(identity=[1.0, -0.5]).vertices,
                       atol=1e-5)
    face = model.sample(identity=[1.0, -0.5], expression=[0.5])
    fit = model.fit(face)
    assert np.allclose(fit.identity, [1.0, -0.5], atol=1e-6) and np.allclose(fit.expression, [0.5, 0.0], atol=1e-6)
    # Reconstruction from the front half only: the rest comes back, with
    # larger uncertainty where nothing was seen.
    v = face.vertices
    seen = np.flatnonzero(v[:, 2] > np.median(v[:, 2]))
    rec = model.reconstruct(face, seen, noise_sd=1e-3)
    assert np.abs(rec.mesh.vertices - v).max() < 1e-3
    hidden = np.setdiff1d(np.arange(len(v)), seen)
    assert rec.vertex_sd[hidden].mean() > rec.vertex_sd[seen].mean()
    assert np.array_equal(model.sample(seed=7).vertices, model.sample(seed=7).vertices)
    # A model is a prior: the same topology as the built-in template.
    r = morphface.register(JAMES, landmarks_of(JAMES_LANDMARKS), prior=model)
    assert r.used_prior
    assert model.colour_components is None


def test_colour_model_build_fit_and_draw(tmp_path):
    templ = morphface.Template.ict()
    base = templ.mesh.vertices
    n = len(base)
    # Three people whose colours mix two patterns; one expression each (not used by the colour PCA).
    pattern = np.stack([np.tanh(base[:, 0] / 5), np.tanh(base[:, 1] / 8), np.zeros(n)], axis=1)
    colours = [np.clip(0.5 + a * pattern, 0, 1) for a in (0.1, -0.2, 0.3)]
    faces = [base, base + 0.1, base * 1.01, base * 1.01 + 0.1, base - 0.1, base - 0.2]
    model = morphface.Model.build(faces, ["a", "a", "b", "b", "c", "c"], ["neutral", "smile"] * 3,
                                  templ.mesh.triangles, np.array([], dtype=np.int64), identity_components=2,
                                  expression_components=2,
                                  colours=[colours[0], None, colours[1], None, colours[2], None])
    # The three colours differ along one pattern: one direction of variation.
    assert model.colour_components in (1, 2)
    mean = model.colour()
    assert mean.shape == (n, 3) and np.allclose(mean, 0.5 + 0.0667 * pattern, atol=1e-3)
    # A new mix of the patterns, seen at half of the vertices, comes back everywhere.
    truth = np.clip(0.5 - 0.15 * pattern, 0, 1)
    seen = np.flatnonzero(base[:, 0] > 0)
    beta = model.fit_colour(truth, seen)
    assert np.abs(model.colour(beta) - truth).max() < 0.01
    # Instances are coloured, and the colour model survives the native file.
    assert model.sample(identity=[0.5]).colors.shape == (n, 4)
    model.save(tmp_path / "c.npz")
    assert morphface.Model.load(tmp_path / "c.npz").colour_components == model.colour_components


# --- bad input ------------------------------------------------------------


@pytest.mark.parametrize(
    "vertices, triangles, message",
    [
        (np.zeros((4, 2)), np.array([[0, 1, 2]]), "shape"),
        (np.zeros((4, 3), np.float32), np.array([[0, 1, 2]]), "float64"),
        (np.zeros((3, 4))[:, :3], np.array([[0, 1, 2]]), "C-contiguous"),
        (np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]]), np.array([[0, 1, 2]]), "finite"),
        (np.eye(3), np.array([[0, 1, 3]]), r"\[0, 3\)"),
        (np.eye(3), np.array([[0, -1, 2]]), r"\[0, 3\)"),
        (np.eye(3), np.array([[0.0, 1.0, 2.0]]), "integer"),
        (np.eye(3), np.array([0, 1, 2]), "shape"),
        ([[0.0, 0, 0]], np.array([[0, 1, 2]]), "numpy array"),
    ],
)
def test_bad_arrays_are_value_errors(vertices, triangles, message):
    with pytest.raises(ValueError, match=message):
        morphface.Mesh(vertices, triangles)


def test_library_errors_are_morphface_errors(tmp_path, james):
    with pytest.raises(morphface.FileError) as e:
        morphface.Mesh.load(tmp_path / "missing.ply")
    assert isinstance(e.value, OSError) and e.value.status == 6 and "missing.ply" in str(e.value)
    bad = tmp_path / "bad.ply"
    bad.write_text("ply\nformat ascii 1.0\nelement vertex 2\nend_header\n1 2\n")
    with pytest.raises(morphface.ParseError):
        morphface.Mesh.load(bad)
    with pytest.raises(ValueError, match="68"):
        morphface.register(james, np.zeros((5, 3)))
    with pytest.raises(ValueError, match="method"):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), method="magic")
    with pytest.raises(morphface.InvalidArgumentError, match="scan_resolution"):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), scan_resolution=-1.0)
    with pytest.raises(morphface.FileError):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), prior=str(tmp_path / "no-prior.npz"))
    # A model of another topology as the prior: the library's own refusal.
    small = morphface.Model.build([np.eye(3), 1.1 * np.eye(3)], ["a", "b"], ["neutral", "neutral"],
                                  np.array([[0, 1, 2]]), np.array([0, 1, 2]), identity_components=1,
                                  expression_components=0)
    with pytest.raises(morphface.InvalidArgumentError, match="the prior has 3 vertices"):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), prior=small)
    with pytest.raises(TypeError, match="prior"):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), prior=3)
    # Collinear landmarks: the library's own check, as a status.
    line = np.full((68, 3), np.nan)
    line[:3] = [[0, 0, 0], [1, 0, 0], [2, 0, 0]]
    with pytest.raises(morphface.DegenerateError):
        morphface.register(james, line)
    # A flat sheet has no face to find.
    xs, ys = np.meshgrid(np.arange(20.0), np.arange(20.0))
    sheet_v = np.c_[xs.ravel(), ys.ravel(), np.zeros(400)]
    quads = np.array([[i * 20 + j, i * 20 + j + 1, (i + 1) * 20 + j] for i in range(19) for j in range(19)])
    with pytest.raises(morphface.NoOverlapError):
        morphface.landmarks(morphface.Mesh(sheet_v, quads))


def test_progress_and_cancellation(james):
    seen = []
    r = morphface.register(james, landmarks_of(JAMES_LANDMARKS), progress=seen.append)
    assert seen and seen == sorted(seen) and 0 <= seen[0] and seen[-1] <= 1
    with pytest.raises(morphface.CancelledError):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), progress=lambda f: f < 0.3)
    # An exception in the callback stops the registration and comes out as itself.
    def boom(f):
        raise KeyError("from the callback")
    with pytest.raises(KeyError, match="from the callback"):
        morphface.register(james, landmarks_of(JAMES_LANDMARKS), progress=boom)
    assert r.mesh.vertex_count == 9409


def test_keyboard_interrupt_stops_a_registration(james):
    # What Ctrl-C does: the signal handler raises in the main thread at the
    # next check, here from the progress callback's first call. Python's own
    # handler is installed for the test: a process started in the background
    # by a non-interactive shell (a CI script's `&`) inherits SIGINT ignored,
    # and then interrupt_main does nothing.
    import _thread
    import signal

    calls = []

    def interrupt_once(f):
        if not calls:
            _thread.interrupt_main()
        calls.append(f)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            morphface.register(james, landmarks_of(JAMES_LANDMARKS), progress=interrupt_once)
    finally:
        signal.signal(signal.SIGINT, previous)
    assert len(calls) <= 2, "stopped at once, not at the end"


# --- threads ----------------------------------------------------------------


def test_four_threads_register_at_once(james, james_registered):
    scans = [(JAMES, landmarks_of(JAMES_LANDMARKS)), (FLAME, landmarks_of(FLAME_LANDMARKS))] * 2
    sequential = [morphface.register(s, lm).mesh.vertices for s, lm in scans]
    running, peak, lock = [0], [0], threading.Lock()

    def one(job):
        s, lm = job
        with lock:
            running[0] += 1
            peak[0] = max(peak[0], running[0])
        try:
            return morphface.register(s, lm).mesh.vertices
        finally:
            with lock:
                running[0] -= 1

    with ThreadPoolExecutor(4) as pool:
        parallel = list(pool.map(one, scans))
    for a, b in zip(sequential, parallel):
        assert np.array_equal(a, b)
    assert peak[0] > 1, "the GIL is released: registrations overlap"
    assert np.array_equal(sequential[0], james_registered.mesh.vertices)


def test_point_clouds_become_scans(tmp_path, james):
    # The scan's vertices alone: triangulated, every point kept in order.
    cloud = morphface.Mesh.from_cloud(james.vertices)
    assert np.array_equal(cloud.vertices, james.vertices)
    used = np.unique(cloud.triangles)
    assert len(used) > 0.97 * len(james.vertices)
    # An organised depth image with holes (NaN): triangles only between valid pixels.
    h, w = 30, 40
    yy, xx = np.mgrid[0:h, 0:w]
    z = 500.0 + 0.1 * xx
    image = np.stack([xx - w / 2, yy - h / 2, z], axis=-1).reshape(-1, 3).astype(np.float64)
    image[::7] = np.nan
    grid = morphface.Mesh.from_cloud(image, grid=(w, h))
    assert np.isfinite(grid.vertices[grid.triangles.ravel()]).all()
    assert len(grid.triangles) > 1500
    with pytest.raises(ValueError, match="40 x 31"):
        morphface.Mesh.from_cloud(image, grid=(w, h + 1))
