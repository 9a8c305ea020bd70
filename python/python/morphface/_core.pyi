"""Type stubs of the extension module (python/src/lib.rs).

Conventions: vertices float64 (n, 3) in the data's own units; triangles
integer (m, 3), counter-clockwise seen from outside; landmarks (68, 3) in
iBUG-68 order, NaN rows for missing points (51 inner points, iBUG 17-67,
are accepted and filled up). Input arrays must be C-contiguous numpy arrays
of those dtypes, or a ValueError names the argument. Every array returned is
a new array the caller owns.
"""

import os
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, "os.PathLike[str]"]
ScanLike = Union["Mesh", PathLike, Any]  # Any: a trimesh.Trimesh

class Mesh:
    def __init__(self, vertices: npt.NDArray[np.float64], triangles: npt.NDArray[np.integer]) -> None: ...
    @staticmethod
    def load(path: PathLike) -> "Mesh":
        """PLY, OBJ, OFF, STL or VRML, by extension."""
    @staticmethod
    def load_scan(path: PathLike, max_edge_ratio: float = 4.0) -> "Mesh":
        """A mesh file as load() reads it, or a point cloud (.pcd, a file without faces) triangulated."""
    @staticmethod
    def from_cloud(
        points: npt.NDArray[np.float64],
        grid: Optional[Tuple[int, int]] = None,
        viewpoint: Optional[Sequence[float]] = None,
        max_edge_ratio: float = 4.0,
    ) -> "Mesh":
        """A point cloud triangulated as a scan: organised on its (width, height) grid, else by projection."""
    def save(self, path: PathLike) -> None:
        """The format of the extension; PLY is binary float64."""
    @staticmethod
    def from_trimesh(mesh: Any) -> "Mesh": ...
    def to_trimesh(self) -> Any:
        """A trimesh.Trimesh with process=False (vertex order kept)."""
    def repaired(self) -> "Mesh":
        """A repaired copy, as register() repairs a scan first."""
    @property
    def vertices(self) -> npt.NDArray[np.float64]: ...
    @property
    def triangles(self) -> npt.NDArray[np.int64]: ...
    @property
    def vertex_count(self) -> int: ...
    @property
    def triangle_count(self) -> int: ...

class Template:
    def __init__(self, mesh: Mesh, landmarks: npt.ArrayLike) -> None:
        """landmarks: the vertex of each landmark, -1 where there is none."""
    @staticmethod
    def ict() -> "Template":
        """The built-in template: the ICT FaceKit neutral face, 68 landmarks."""
    @staticmethod
    def load(mesh: PathLike, landmarks: PathLike) -> "Template": ...
    @property
    def mesh(self) -> Mesh: ...
    @property
    def landmarks(self) -> npt.NDArray[np.int64]: ...

class ModelFit:
    identity: npt.NDArray[np.float64]
    """Posterior mean identity coefficients, in standard deviations."""
    expression: npt.NDArray[np.float64]
    mesh: Mesh
    """The whole face reconstructed, in the data's frame."""
    vertex_sd: npt.NDArray[np.float64]
    """Posterior RMS uncertainty per vertex (data units)."""
    noise_sd: float
    pose: npt.NDArray[np.float64]
    """4 x 4 similarity from the model's frame to the data's."""

class Model:
    @staticmethod
    def load(path: PathLike) -> "Model": ...
    def save(self, path: PathLike) -> None: ...
    @staticmethod
    def build(
        faces: Sequence[Union[Mesh, npt.NDArray[np.float64]]],
        identities: Sequence[str],
        expressions: Sequence[str],
        triangles: npt.NDArray[np.integer],
        landmarks: npt.NDArray[np.integer],
        identity_components: int = 40,
        expression_components: int = 40,
        alignment: str = "none",
    ) -> "Model":
        """Two PCAs over faces in one topology; "neutral" once per identity."""
    @property
    def vertex_count(self) -> int: ...
    @property
    def identity_components(self) -> int: ...
    @property
    def expression_components(self) -> int: ...
    @property
    def identity_sd(self) -> npt.NDArray[np.float64]: ...
    @property
    def expression_sd(self) -> npt.NDArray[np.float64]: ...
    @property
    def triangles(self) -> npt.NDArray[np.int64]: ...
    @property
    def landmarks(self) -> npt.NDArray[np.int64]: ...
    def sample(
        self,
        identity: Optional[Sequence[float]] = None,
        expression: Optional[Sequence[float]] = None,
        seed: Optional[int] = None,
    ) -> Mesh: ...
    def fit(
        self,
        face: Union[Mesh, npt.NDArray[np.float64]],
        observed: Optional[npt.NDArray[np.integer]] = None,
        *,
        rigid: bool = False,
        robust: bool = False,
        noise_sd: Optional[float] = None,
        identity_components: Optional[int] = None,
        expression_components: Optional[int] = None,
    ) -> ModelFit: ...
    def reconstruct(
        self,
        face: Union[Mesh, npt.NDArray[np.float64]],
        observed: npt.NDArray[np.integer],
        *,
        rigid: bool = False,
        robust: bool = False,
        noise_sd: Optional[float] = None,
    ) -> ModelFit: ...

class Registration:
    mesh: Mesh
    """The template's topology in the scan's frame and units."""
    corresponded: npt.NDArray[np.bool_]
    distances: npt.NDArray[np.float64]
    landmarks: npt.NDArray[np.float64]
    alignment: npt.NDArray[np.float64]
    metrics: dict
    timings: dict
    detection: Optional[dict]
    landmark_trust: float
    used_prior: bool

def register(
    scan: ScanLike,
    landmarks: Optional[npt.NDArray[np.float64]] = None,
    template: Optional[Template] = None,
    prior: Union[str, PathLike, Model, None] = None,
    *,
    method: str = "laplacian",
    scan_resolution: Optional[float] = 0.6,
    repair: bool = True,
    clean_distance_iod: Optional[float] = 0.35,
    back_shell: bool = True,
    mouth_curve: bool = False,
    progress: Optional[Callable[[float], Optional[bool]]] = None,
) -> Registration:
    """Registers the template (the built-in ICT face by default) onto a scan,
    as `morphface register` does. prior: None or "auto" (the built-in ICT
    prior for the ICT topology), "none" (the plain method), a prior or model
    file (.npz, .h5), or a Model on the template's topology.
    progress(fraction) returning False cancels (CancelledError); Ctrl-C
    stops it with KeyboardInterrupt. The GIL is released while it runs."""

def landmarks(scan: ScanLike, prior: str = "auto") -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The 68 landmarks found in a scan (any pose and unit), NaN where not
    shown, and a confidence in [0, 1] per landmark."""

def version() -> str: ...
