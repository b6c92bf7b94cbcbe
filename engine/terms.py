"""Per-term outputs (AOVs): each term of the lighting equation as its own image.

The equation is linear in the channel tables (:mod:`engine.tables`), so a term is a render
with the other tables zeroed: ``ambient`` keeps A, ``diffuse`` D, ``specular`` S,
``background`` the background; a light's terms keep only that light's rows of D and S. The
G-buffer, the geometry and the full tables are reused; each term costs one more shading pass
(and, for flat and Gouraud faces, one more per-point pass), with only the lights it needs
(:func:`term_inputs`). docs/shading.md, "Per-term
outputs".

A term list is a comma-separated string (the ``--terms`` flag) or a sequence of tokens:

==================  ===========================================================  ==============
token               layer                                                        layer name
==================  ===========================================================  ==============
``ambient``         k_a ⊙ I_a                                                    ``ambient``
``diffuse``         Σ_L g_L · k_d ⊙ I_L                                          ``diffuse``
``specular``        Σ_L h_L · k_s ⊙ I_L                                          ``specular``
``background``      the background where no geometry is (0 elsewhere)            ``background``
``diffuse:NAME``    the diffuse term of the light named NAME                     ``diffuse.NAME``
``specular:NAME``   its specular term                                            ``specular.NAME``
``light:NAME``      both terms of that light (a light group)                     ``light.NAME``
``lights``          ``diffuse:NAME`` and ``specular:NAME`` for every light
==================  ===========================================================  ==============

``ambient + diffuse + specular + background`` is the full render; the ``diffuse:NAME`` of all
lights sum to ``diffuse``, and so on. In layer and file names a light's name keeps letters,
digits, ``-`` and ``_``; other runs of characters become ``_`` (``light[0]`` → ``light_0``).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from spectra.naming import did_you_mean

from .errors import SceneError
from .kernels.lighting import Lights, Materials
from .scene import Scene
from .tables import ChannelTables

TERMS = ("ambient", "diffuse", "specular", "background")
"""Whole terms of the equation (plus the background, so that the layers can sum to the image)."""
LIGHT_TERMS = ("diffuse", "specular", "light")
"""Terms that can be taken for one light (``light``: its diffuse and specular together)."""
TOKENS = (*TERMS, "lights", *(f"{t}:NAME" for t in LIGHT_TERMS))


@dataclass(frozen=True)
class Term:
    """One layer: ``kind`` is a :data:`TERMS` entry or ``"light"`` (diffuse + specular),
    ``light`` the index of the one light it keeps (None: every light), ``name`` the layer name
    (EXR channel prefix, PNG file infix)."""

    name: str
    kind: str
    light: int | None = None


def layer_safe(name: str) -> str:
    """A light's name as it appears in layer and file names (letters, digits, - and _)."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_") or "light"


def parse_terms(spec: str | Iterable[str], scene: Scene, *, where: str = "terms") -> tuple[Term, ...]:
    """The layers of a term list (a comma-separated string or tokens; see the module), in the
    order given, duplicates dropped. :class:`SceneError` naming ``where`` for an unknown term
    or light name, an empty list, or ``lights`` in a scene without lights."""
    tokens = [t.strip() for t in (spec.split(",") if isinstance(spec, str) else spec)]
    tokens = [t for t in tokens if t]
    if not tokens:
        raise SceneError(f"{where}: nothing to split: expected a comma-separated list of "
                         f"{', '.join(TOKENS)}")
    names = [light.name for light in scene.lights]
    out: dict[str, Term] = {}

    def add(kind: str, i: int) -> None:
        layer = f"{kind}.{layer_safe(names[i])}"
        if layer in out and out[layer].light != i:
            j = out[layer].light
            raise SceneError(f"{where}: lights {names[j]!r} and {names[i]!r} have the same layer "
                             f"name {layer!r}; give them distinct names (letters, digits, - and _)")
        out.setdefault(layer, Term(layer, kind, i))
    for token in tokens:
        kind, sep, light = token.partition(":")
        kind = kind.strip().lower()
        if not sep:
            if kind in TERMS:
                out.setdefault(kind, Term(kind, kind))
                continue
            if kind == "lights":
                if not names:
                    raise SceneError(f"{where}: 'lights': the scene {scene.name} has no lights to "
                                     "split the terms by")
                for i in range(len(names)):
                    add("diffuse", i)
                    add("specular", i)
                continue
            raise SceneError(f"{where}: unknown term {token!r}" + did_you_mean(kind, [*TERMS, "lights"])
                             + f"; expected {', '.join(TOKENS)}")
        if kind not in LIGHT_TERMS:
            raise SceneError(f"{where}: {token!r}: only {', '.join(LIGHT_TERMS)} can be taken per "
                             "light ('diffuse:NAME'); ambient and background have no light"
                             if kind in TERMS else
                             f"{where}: unknown term {kind!r} in {token!r}"
                             + did_you_mean(kind, LIGHT_TERMS) + f"; expected {', '.join(TOKENS)}")
        add(kind, _light_index(light.strip(), names, scene, where, token))
    return tuple(out.values())


def _light_index(name: str, names: list[str], scene: Scene, where: str, token: str) -> int:
    if not names:
        raise SceneError(f"{where}: {token!r}: the scene {scene.name} has no lights")
    for match in (lambda n: n == name, lambda n: n.lower() == name.lower()):
        found = [i for i, n in enumerate(names) if match(n)]
        if len(found) == 1:
            return found[0]
        if len(found) > 1:
            raise SceneError(f"{where}: {token!r}: {len(found)} lights are named {name!r}; give "
                             "them distinct names")
    raise SceneError(f"{where}: {token!r}: no light is named {name!r}" + did_you_mean(name, names)
                     + f"; the lights are {', '.join(map(repr, names))}")


def term_inputs(tables: ChannelTables, lights: Lights, materials: Materials, term: Term,
                source: np.ndarray) -> tuple[ChannelTables, Lights, Materials]:
    """The tables, lights and materials of the shading pass of ``term``: its tables
    (:func:`term_tables`), and only the light entries it needs (none for ambient and
    background; the entries of the one scene light of a per-light term — an area light's K
    samples — with their rows of the tables); a diffuse term also skips the specular work
    (``has_specular`` false). ``source`` (E,) maps each light entry to its scene light
    (:class:`engine.lights.LightEntries`). The values are those of the full tables with the
    other terms zeroed; the pass is only cheaper."""
    t = term_tables(tables, term, source)
    if term.kind in ("ambient", "background"):
        keep = np.zeros(source.shape[0], dtype=bool)
    elif term.light is None:
        keep = np.ones(source.shape[0], dtype=bool)
    else:
        keep = source == term.light
    c = np.ascontiguousarray
    # every array cut to the kept entries; the render's own directed flag, not the kept
    # entries': a term pass then runs the specialisation the render compiled (the same values)
    lights = lights._replace(**{name: c(value[keep]) for name, value in lights._asdict().items()
                                if name != "directed"})
    t = t._replace(diffuse=c(t.diffuse[:, keep]), specular=c(t.specular[:, keep]))
    if term.kind == "diffuse":
        materials = Materials(materials.shininess, materials.blinn,
                              np.zeros_like(materials.has_specular))
    return t, lights, materials


def term_tables(tables: ChannelTables, term: Term, source: np.ndarray) -> ChannelTables:
    """``tables`` with everything but ``term`` zeroed (new arrays; ``tables`` is unchanged);
    ``source`` (E,) maps light entries to scene lights."""
    zero = np.zeros_like
    a = tables.ambient if term.kind == "ambient" else zero(tables.ambient)
    bg = tables.background if term.kind == "background" else zero(tables.background)
    d, s = zero(tables.diffuse), zero(tables.specular)
    lights = slice(None) if term.light is None else (source == term.light)
    if term.kind in ("diffuse", "light"):
        d[:, lights] = tables.diffuse[:, lights]
    if term.kind in ("specular", "light"):
        s[:, lights] = tables.specular[:, lights]
    return tables._replace(ambient=a, diffuse=d, specular=s, background=bg)
