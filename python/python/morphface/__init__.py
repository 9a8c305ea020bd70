"""morphface: 3D morphable models of human faces with expressions.

Registration of a face template onto raw scans (any unit and pose, with or
without landmarks), two-PCA models built from registered faces, and their
fits, over the same Rust core as the C ABI and the ``morphface`` command.

Arrays are numpy: vertices float64 (n, 3) in the data's own units (the
library never assumes millimetres), triangles integer (m, 3) vertex indices,
counter-clockwise seen from outside, landmarks (68, 3) in iBUG-68 order with
NaN rows for missing points. Input arrays must be C-contiguous and of those
dtypes; anything else is a ``ValueError`` naming the argument. Long calls
release the GIL, so registrations on a thread pool run side by side.

    >>> import morphface
    >>> scan = morphface.Mesh.load("scan.ply")
    >>> r = morphface.register(scan, landmarks)        # landmarks: (68, 3)
    >>> r.mesh.save("registered.ply"); r.metrics["point_to_surface_mean"]
"""

from ._core import (
    Mesh,
    Model,
    ModelFit,
    Registration,
    Template,
    landmarks,
    register,
    version,
)
from ._errors import (
    CancelledError,
    DegenerateError,
    Error,
    FileError,
    InternalError,
    InvalidArgumentError,
    InvalidMeshError,
    NoOverlapError,
    NotConvergedError,
    ParseError,
    UnsupportedError,
)

__version__ = version()

__all__ = [
    "Mesh",
    "Model",
    "ModelFit",
    "Registration",
    "Template",
    "landmarks",
    "register",
    "version",
    "Error",
    "CancelledError",
    "DegenerateError",
    "FileError",
    "InternalError",
    "InvalidArgumentError",
    "InvalidMeshError",
    "NoOverlapError",
    "NotConvergedError",
    "ParseError",
    "UnsupportedError",
]
