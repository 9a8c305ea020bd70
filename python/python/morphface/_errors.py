"""The exceptions of morphface, one per status of the C ABI (include/morphface.h).

Every error the library reports is a ``morphface.Error``; its ``status`` is
the C status code. Errors about arguments, meshes and files also derive from
the built-in exception a Python user would catch (``ValueError``, ``OSError``).
"""


class Error(Exception):
    """Base class of the library's errors."""

    status = 0


class InvalidArgumentError(Error, ValueError):
    """An argument is out of its documented range (MF_ERROR_INVALID_ARGUMENT)."""

    status = 2


class InvalidMeshError(Error, ValueError):
    """The mesh is not valid for the operation: empty, an index out of range,
    a non-finite coordinate (MF_ERROR_INVALID_MESH)."""

    status = 4


class DegenerateError(InvalidMeshError):
    """A degenerate triangle or landmark configuration where a proper one is
    needed (MF_ERROR_DEGENERATE)."""

    status = 5


class FileError(Error, OSError):
    """The operating system refused a file operation (MF_ERROR_IO)."""

    status = 6


class ParseError(Error, ValueError):
    """A file's content is malformed or truncated (MF_ERROR_PARSE)."""

    status = 7


class UnsupportedError(Error):
    """A format, variant or feature that is not supported (MF_ERROR_UNSUPPORTED)."""

    status = 8


class CancelledError(Error):
    """The registration was cancelled by its progress callback (MF_ERROR_CANCELLED)."""

    status = 9


class NoOverlapError(Error):
    """The scan does not overlap the aligned template, or no face was found
    in it (MF_ERROR_NO_OVERLAP)."""

    status = 10


class NotConvergedError(Error):
    """The registration diverged or a system was singular (MF_ERROR_NOT_CONVERGED)."""

    status = 11


class InternalError(Error):
    """A bug inside the library; please report it with the message (MF_ERROR_INTERNAL)."""

    status = 99


_BY_STATUS = {
    c.status: c
    for c in (
        InvalidArgumentError,
        InvalidMeshError,
        DegenerateError,
        FileError,
        ParseError,
        UnsupportedError,
        CancelledError,
        NoOverlapError,
        NotConvergedError,
        InternalError,
    )
}


def error_class(status: int) -> type:
    """The exception class of a C status (the extension module calls this)."""
    return _BY_STATUS.get(status, Error)
