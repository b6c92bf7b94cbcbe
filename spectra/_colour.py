"""colour-science, imported on first use and without its plotting sub-package.

Importing colour-science costs about 1 s of CPU (half of it scipy.interpolate, which colour
subclasses at import), more than a warm render of the demo spends on pixels. The colour side
therefore never imports it at module level: :data:`colour` is a stand-in module whose first
attribute access imports the real one (:func:`import_colour`), and the values a render needs
come from the on-disk cache (:mod:`spectra.table_cache`) when it holds them, so that a warm
render does not import colour-science at all.

``import colour`` imports ``colour.plotting``, which imports matplotlib.pyplot (about 1.2 s
more, for a module the engine never uses; the commands that plot import matplotlib
themselves). While colour initialises, an empty placeholder stands in for
``colour.plotting``; it is taken out of ``sys.modules`` afterwards, so a later ``import
colour.plotting`` (or ``from colour.plotting import ...``) imports the real one. Nothing
changes if colour was imported before.
"""

from __future__ import annotations

import sys
import types


def import_colour() -> types.ModuleType:
    """The colour-science module, imported now if it was not (without colour.plotting)."""
    module = sys.modules.get("colour")
    if module is not None:
        return module
    sys.modules["colour.plotting"] = types.ModuleType("colour.plotting")
    try:
        import colour as module
    finally:
        sys.modules.pop("colour.plotting", None)
    return module


def colour_imported() -> bool:
    """Whether colour-science has been imported (by anyone) in this process."""
    return "colour" in sys.modules


class _LazyColour(types.ModuleType):
    """Attribute access imports colour-science and forwards to it (``colour.SDS_ILLUMINANTS``)."""

    def __getattr__(self, name: str):
        return getattr(import_colour(), name)


colour = _LazyColour("colour", "colour-science, imported on first attribute access")
"""Stand-in for ``import colour``: ``from ._colour import colour`` at module level costs nothing."""


def is_spectral_distribution(value) -> bool:
    """``isinstance(value, colour.SpectralDistribution)`` without importing colour-science (an
    object of that class cannot exist before colour-science has been imported)."""
    return colour_imported() and isinstance(value, sys.modules["colour"].SpectralDistribution)


def is_multi_spectral_distributions(value) -> bool:
    """``isinstance(value, colour.MultiSpectralDistributions)``, likewise without importing it."""
    return colour_imported() and isinstance(value, sys.modules["colour"].MultiSpectralDistributions)
