"""The one exception type of the geometry side."""


class SceneError(ValueError):
    """Bad input to the engine: a scene file, a key in it, a mesh file, an output path.

    The message names the file, the key and what was expected; the command line prints it as
    it is (no traceback) and exits with status 2.
    """


def spectral_output_error(where: str, missing: str = "mode") -> SceneError:
    """The one message for a spectral output (``--exr-layout spectral``, ``spectrum=True``)
    asked of what has no per-wavelength samples: an RGB-mode render (``missing="mode"``) or a
    result rendered without its spectrum (``missing="spectrum"``)."""
    if missing == "spectrum":
        what = "the result has no per-pixel spectrum: render with spectrum=True"
    else:
        what = "needs --mode spectral or exact (RGB mode has no per-wavelength samples)"
    return SceneError(f"{where}: a spectral output (--exr-layout spectral, spectrum=True) {what}")
