"""File outputs of a render: PNG (display-mapped sRGB) and EXR (scene-linear HDR: RGB, XYZ and
spectral layouts), written atomically.

* :mod:`engine.output.save` — :func:`save_result` (the format from the file's extension),
  :func:`display_image` (the 8-bit image a PNG holds) and :func:`png_bytes`.
* :mod:`engine.output.png` — 8-bit PNG encoding and writing.
* :mod:`engine.output.exr` — the three EXR layouts, and reading them back.
* :mod:`engine.output.atomic` — a temporary file in the target folder, then a rename.
"""

from .save import check_output, display_image, png_bytes, save_result, term_path

__all__ = ["check_output", "display_image", "png_bytes", "save_result", "term_path"]
