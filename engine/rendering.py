"""``render()``: scene → XYZ, linear sRGB and (on request) per-pixel spectra.

Pipeline (data flows one way; docs/design.md, "Architecture"): settings → wavelength
sampling → channel tables (:mod:`engine.tables`) → vertex stage (world → camera space,
facing) → visibility (:mod:`engine.kernels.raster`, a G-buffer of face ids and
perspective-correct barycentrics) → flat faces and Gouraud vertices → per-pixel shading
pass (:mod:`engine.kernels.shading`) → XYZ → linear sRGB.
"""

from __future__ import annotations

import dataclasses
import time
from functools import partial
from dataclasses import dataclass, field
from typing import Any, Callable, NamedTuple

import numpy as np

from spectra import (Sampling, SpectrumError, WavelengthRange, luminance_rgb, make_sampling,
                     rgb_sampling, spectrum_xyz, white_balance, xyz_to_linear_srgb)
from spectra.colorimetry import XYZ_TO_SRGB_MATRIX
from spectra.sampling import DEFAULT_RGB_SPACE, SCENE_ADAPTIVE

from . import compile_ahead
from .buffers import Outputs, gbuffer, layer_buffers, released_outputs, remember_outputs
from .camera import CameraFrame, camera_frame
from .errors import SceneError, spectral_output_error
from .kernels import NUMPY_BELOW, check_cache
from .kernels.lighting import DIRECTIONAL, POINT, SPOT, Lights, Materials, View, directed_lights
from .kernels.raster import camera_coordinates, interleaved_bands, raster_positions, rasterize
from .kernels.shading import (FLAT, GOURAUD, PHONG, SHADE_BAND, Frame, Geometry, PointColours,
                              Points, Polygons, Surfaces, back_facing, back_facing_numpy,
                              frame_bound, shade_pixels, shade_points)
from .kernels.visibility import (BVH, EPSILON_SCALE, CameraRays, KtTextures, Occluders, build_bvh,
                                 make_occluders, no_occluders, view_layers)
from .lights import LightEntries, light_entries
from .meshes import Mesh
from .numba_setup import set_up_numba
from .scene import OutputSettings, RenderSettings, Scene, check_scene, scene_notes
from .kernels.texturing import SLOTS, Texturing, no_texturing
from .tables import (ChannelTables, TextureTables, build_tables, build_texture_tables,
                     build_transmittance_textures, constant_attenuation, scene_light_spectrum,
                     scene_textures, scene_transmits, table_layout)
from .textures import FILTERS, WRAPS, flat_levels, levels_max
from .vectors import cross_rows

FLOAT32_MAX = float(np.finfo(np.float32).max)
MAX_LAYERS = 4
"""Transmitting surfaces a pixel sees in front of its nearest opaque surface (docs/design.md,
"Transmission"); farther ones are dropped, and counted in a note."""
_SHADING_CODES = {"flat": FLAT, "gouraud": GOURAUD, "phong": PHONG}


@dataclass
class RenderResult:
    """What :func:`render` returns.

    Attributes
    ----------
    xyz : (H, W, 3) float32, or None
        CIE XYZ, 0–1 scale (a white diffuser lit head-on by a light of intensity I has Y = I).
        None with a camera sensor (``settings.sensor``): that render integrates against the
        camera instead of the observer.
    rgb : (H, W, 3) float32
        Scene-linear sRGB (values below 0 and above 1 kept), white-balanced or achromatic
        only if asked for; with a sensor, camera RGB (:mod:`spectra.sensors`).
    spectrum : (H, W, N) float32 or None
        Per-pixel radiance at the N samples, only when ``spectrum=True`` (spectral mode).
    wavelengths : (N,) float64
        Sample wavelengths, nm (bin centres; for RGB mode the primaries' dominant wavelengths).
    mask : (H, W) bool
        Pixels whose centre is covered by geometry.
    object_id : (H, W) int32
        Index into ``scene.objects`` of the visible object, −1 for background.
    timings : dict[str, float]
        Seconds per stage: ``tables``, ``vertex``, ``raster``, ``shadows`` (building the BVH, once
        per set of meshes), ``shade``, ``colour``, ``total``.
    settings : RenderSettings
        The settings actually used (scene file values with the overrides applied).
    sampling : Sampling
        The wavelength sampling (or the RGB pseudo-sampling) used.
    notes : list[str]
        Things the user should know (e.g. values clamped to the float32 range).
    output : OutputSettings
        How the result is written by default (the scene's display, exposure, EXR and
        colourspace keys; :func:`engine.output.save_result` takes overrides).
    adopted_white : (3,) float64 or None
        With ``white_balance``: XYZ of the white adapted from (its chromaticity is what
        matters), so that an output in another colourspace adapts it to that space's white.
    terms : dict[str, RenderResult]
        With ``render(..., terms=...)``: one result per layer (``"ambient"``, ``"diffuse"``,
        ``"diffuse.key"``, ...; :mod:`engine.terms`), sharing this result's mask, object ids,
        settings and sampling; empty otherwise. :func:`engine.output.save_result` writes them
        as EXR layers or PNGs next to the output.
    """

    xyz: np.ndarray
    rgb: np.ndarray
    spectrum: np.ndarray | None
    wavelengths: np.ndarray
    mask: np.ndarray
    object_id: np.ndarray
    timings: dict[str, float]
    settings: RenderSettings
    sampling: Sampling
    notes: list[str] = field(default_factory=list)
    output: OutputSettings = field(default_factory=OutputSettings)
    adopted_white: np.ndarray | None = None
    terms: dict[str, RenderResult] = field(default_factory=dict)

    @property
    def mode(self) -> str:
        return self.settings.mode

    def display_image(self, **output: Any) -> np.ndarray:
        """``(H, W, 3)`` uint8: the display-mapped sRGB image, as a PNG of this result holds it
        (``self.output`` with the overrides given; :func:`engine.output.display_image`)."""
        from .output import display_image

        return display_image(self, **output)

    def _repr_png_(self) -> bytes:
        """PNG bytes of :meth:`display_image`, so that Jupyter shows the image inline."""
        from .output import png_bytes

        return png_bytes(self)

    def __repr__(self) -> str:
        s = self.settings
        h, w = self.mask.shape
        kind = f"{s.mode} N={self.sampling.n} {self.sampling.placement}" if s.mode == "spectral" else (
            f"exact (1 nm, N={self.sampling.n})" if s.mode == "exact" else "rgb (3 channels)")
        if not s.wavelengths.is_default:
            kind += f", {s.wavelengths}"
        if s.mode == "rgb" and (s.rgb_space != DEFAULT_RGB_SPACE or s.rgb_prefilter != "none"):
            kind = f"rgb (3 channels, {s.rgb_space}, prefilter {s.rgb_prefilter})"
        spec = f"spectrum {self.spectrum.shape}" if self.spectrum is not None else "no spectrum"
        y = self.xyz[..., 1] if self.xyz is not None else self.rgb[..., 1]
        what = "xyz, rgb" if self.xyz is not None else f"camera rgb ({s.sensor.name}), no xyz"
        lines = [f"<RenderResult {kind}, {w}×{h}, {int(np.count_nonzero(self.mask))} of {h * w} "
                 f"pixels covered, {spec}",
                 f"  {what} ({h}, {w}, 3) float32, {'Y' if self.xyz is not None else 'G'} "
                 f"{float(y.min()) if y.size else 0:.4g} to "
                 f"{float(y.max()) if y.size else 0:.4g}; display {self.output.display}, exposure "
                 f"{self.output.exposure:g}",
                 "  timings " + ", ".join(f"{k} {v * 1e3:.1f} ms" for k, v in self.timings.items())]
        if self.notes:
            first = self.notes[0] if len(self.notes[0]) <= 100 else self.notes[0][:99] + "…"
            more = f" (+{len(self.notes) - 1} more)" if len(self.notes) > 1 else ""
            lines.append(f"  notes: {first}{more}")
        return "\n".join(lines) + ">"


_OVERRIDES = ("mode", "samples", "target_de", "placement", "width", "height", "shading", "specular",
              "white_balance", "achromatic", "observer", "sensor", "rgb_space", "rgb_prefilter",
              "wavelengths", "interpolation", "gouraud")
OUTPUT_OPTIONS = ("display", "exposure", "gamma", "log_min", "exr_layout", "half", "colourspace",
                  "cat")
"""Options of how a result is written (:class:`~engine.scene.OutputSettings`): they are
:func:`engine.output.save_result`'s, not :func:`render`'s."""


def effective_settings(scene: Scene, **overrides: Any) -> RenderSettings:
    """The scene's ``[render]`` settings with keyword overrides (None = keep) applied; every
    field is checked as it is set (:class:`~engine.scene.RenderSettings`), so a bad value
    raises :class:`SceneError` naming the option."""
    output = sorted(set(overrides) & set(OUTPUT_OPTIONS))
    if output:
        raise SceneError(f"render(): {output[0]!r} is an output setting, which does not change the "
                         f"render: pass it to engine.output.save_result(result, path, {output[0]}=...)")
    unknown = sorted(set(overrides) - set(_OVERRIDES))
    if unknown:
        raise SceneError(f"render(): unknown option {unknown[0]!r}; known: {', '.join(_OVERRIDES)}")
    return dataclasses.replace(scene.render, **{k: v for k, v in overrides.items() if v is not None})


def estimate_bytes(width: int, height: int, channels: int, n_faces: int = 0, n_vertices: int = 0,
                   layers: int = 0) -> int:
    """Peak memory estimate of a render, bytes: framebuffers, G-buffer (and ``layers``
    transmitting layers of it) and per-face arrays."""
    pixels = width * height
    per_pixel = 4 * channels + 4 + 16 + 8 + 12 + 12 + 4  # out, ids, bary, zbuf, xyz, rgb, object id
    per_pixel += 20 * layers
    per_face = 2 * (9 * 8 + 9 * 8 + 9 * 8 + 8 * 3 + 8) + 4 * channels
    per_vertex = 3 * 8 * 4 + 2 * 4 * channels
    return pixels * per_pixel + n_faces * per_face + n_vertices * per_vertex


def available_bytes() -> int | None:
    """MemAvailable from /proc/meminfo, or None where that cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def _check_memory(settings: RenderSettings, channels: int, scene: Scene) -> None:
    n_faces = sum(o.mesh.faces.shape[0] for o in scene.objects)
    n_vertices = sum(o.mesh.vertices.shape[0] for o in scene.objects)
    layers = MAX_LAYERS if scene_transmits(scene) else 0
    need = estimate_bytes(settings.width, settings.height, channels, n_faces, n_vertices, layers)
    have = available_bytes()
    limit = int(0.8 * have) if have else 2**46
    if need > limit:
        raise SceneError(
            f"{scene.name}: render.width × render.height: {settings.width}×{settings.height} with "
            f"{channels} channels needs about "
            f"{need / 2**30:.1f} GiB but only {limit / 2**30:.1f} GiB may be used (80 % of the "
            "available memory); lower the resolution or the number of samples, or drop the "
            "spectral output")


@dataclass
class _Meshes:
    """The scene's meshes concatenated (world space), with per-face material, shading model,
    object and polygon indices (``face_polygon`` (F,) int64: :attr:`Mesh.polygons` offset to
    number the scene's polygons 0..P-1, a triangle of a mesh without polygons its own);
    :class:`~engine.kernels.shading.Geometry` less the camera-dependent facing and the
    polygons."""

    positions: np.ndarray
    vertex_normals: np.ndarray
    faces: np.ndarray
    face_normals: np.ndarray
    face_material: np.ndarray
    face_shading: np.ndarray
    face_object: np.ndarray
    face_polygon: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    boundaries: tuple[np.ndarray, np.ndarray] | None = None  # polygon boundary edges, on first use
    bvh: BVH | None = None           # built on first use (a render with shadows), then kept
    bvh_seconds: float = 0.0
    transmit_kept: tuple[bytes, BVH] | None = None  # (which faces, their BVH), one object
    epsilon_kept: float | None = None

    def transmit_bvh(self, transmit: np.ndarray) -> BVH:
        """The BVH over the transmitting faces ``transmit`` (F,) bool, kept for the same set.
        The set and its BVH are kept as one tuple, replaced in one assignment: threads
        rendering these meshes with different sets at once (the meshes are shared,
        :func:`_scene_meshes`) each get their own set's BVH."""
        key = np.packbits(transmit).tobytes()
        kept = self.transmit_kept
        if kept is not None and kept[0] == key:
            return kept[1]
        bvh = build_bvh(self.positions, self.faces, use=transmit)
        self.transmit_kept = (key, bvh)
        return bvh

    def polygon_boundaries(self) -> tuple[np.ndarray, np.ndarray]:
        """(offsets (P + 1,), edges (E, 2)) int64: the boundary edges of every polygon (edges of
        its triangles that no other triangle of it shares), polygon p's in
        ``edges[offsets[p]:offsets[p + 1]]``; computed once."""
        if self.boundaries is None:
            self.boundaries = polygon_boundaries(self.faces, self.face_polygon)
        return self.boundaries

    def occluder_bvh(self) -> BVH:
        """The BVH over every face (:func:`engine.kernels.visibility.build_bvh`), built once:
        two-level, one tree per object, so that the shadow rays from a convex or planar
        object's lit side skip that object."""
        if self.bvh is None:
            t = time.perf_counter()
            self.bvh = build_bvh(self.positions, self.faces, face_object=self.face_object,
                                 face_normals=self.face_normals)
            self.bvh_seconds = time.perf_counter() - t
        return self.bvh

    def epsilon(self) -> float:
        """The shadow-ray origin offset: EPSILON_SCALE × the bounding-box diagonal (kept: 7 ms
        a frame at 164k vertices)."""
        if self.epsilon_kept is None:
            if self.positions.shape[0] == 0:
                self.epsilon_kept = 0.0
            else:
                axes = np.ascontiguousarray(self.positions.T)
                extent = float(np.linalg.norm(axes.max(axis=1) - axes.min(axis=1)))
                self.epsilon_kept = EPSILON_SCALE * extent
        return self.epsilon_kept


_MESHES_CACHE: dict[tuple, tuple[list[Mesh], _Meshes]] = {}


def _scene_meshes(scene: Scene, settings: RenderSettings, material_index: dict[str, int]) -> _Meshes:
    """The scene's meshes concatenated for the kernels, with the Gouraud fix-up below.

    The last result is kept (with references to its meshes, so that their ids stay theirs):
    rendering the same objects again (a sweep, a benchmark) skips the copy, which for a mesh
    of 328k triangles costs about 10 ms. Meshes are immutable (:class:`Mesh` is frozen and
    its arrays are not changed in place)."""
    key = (tuple((id(o.mesh), o.material, o.shading) for o in scene.objects), settings.shading,
           tuple(sorted(material_index.items())))
    hit = _MESHES_CACHE.get(key)
    if hit is not None:
        return hit[1]
    meshes = _concatenate_meshes(scene, settings, material_index)
    # Gouraud needs every vertex normal: faces with an undefined (zero) one are shaded per pixel
    # instead, like Phong faces, which use the face normal where the interpolated one vanishes.
    undefined = ~np.any(meshes.vertex_normals != 0.0, axis=1)
    if undefined.any():
        shading = meshes.face_shading
        shading[(shading == GOURAUD) & undefined[meshes.faces].any(axis=1)] = PHONG
    _MESHES_CACHE.clear()
    _MESHES_CACHE[key] = ([o.mesh for o in scene.objects], meshes)
    return meshes


def polygon_boundaries(faces: np.ndarray, face_polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(offsets (P + 1,), edges (E, 2)) int64 for faces (F, 3) and their polygons (F,) numbered
    0..P-1: an edge (a vertex pair, either order) belongs to the boundary of polygon p when
    exactly one triangle of p uses it (the diagonals a quad or a polygon is cut along are used
    twice)."""
    n_poly = int(face_polygon.max()) + 1 if face_polygon.size else 0
    pairs = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    rows = np.column_stack([np.repeat(face_polygon, 3), pairs.min(axis=1), pairs.max(axis=1)])
    unique, counts = np.unique(rows, axis=0, return_counts=True)
    boundary = unique[counts == 1]  # sorted by polygon
    offsets = np.searchsorted(boundary[:, 0], np.arange(n_poly + 1)).astype(np.int64)
    return offsets, np.ascontiguousarray(boundary[:, 1:], dtype=np.int64)


def _concatenate_meshes(scene: Scene, settings: RenderSettings,
                        material_index: dict[str, int]) -> _Meshes:
    pos, vn, faces, fn, fm, fs, fo, fp = [], [], [], [], [], [], [], []
    base = polygon_base = 0
    for k, obj in enumerate(scene.objects):
        m = obj.mesh
        pos.append(m.vertices)
        vn.append(m.vertex_normals)
        faces.append(m.faces + base)
        fn.append(m.face_normals)
        nf = m.faces.shape[0]
        fm.append(np.full(nf, material_index[obj.material], dtype=np.int32))
        fs.append(np.full(nf, _SHADING_CODES[settings.shading or obj.shading], dtype=np.int8))
        fo.append(np.full(nf, k, dtype=np.int32))
        polygons = np.arange(nf, dtype=np.int64) if m.polygons is None else m.polygons
        fp.append(polygons + polygon_base)
        polygon_base += int(polygons.max()) + 1 if nf else 0
        base += m.vertices.shape[0]
    if not pos:
        z3 = np.zeros((0, 3))
        return _Meshes(z3, z3, np.zeros((0, 3), np.int64), z3, np.zeros(0, np.int32),
                       np.zeros(0, np.int8), np.zeros(0, np.int32), np.zeros(0, np.int64))
    return _Meshes(np.ascontiguousarray(np.concatenate(pos), dtype=np.float64),
                   np.ascontiguousarray(np.concatenate(vn), dtype=np.float64),
                   np.ascontiguousarray(np.concatenate(faces), dtype=np.int64),
                   np.ascontiguousarray(np.concatenate(fn), dtype=np.float64),
                   np.concatenate(fm), np.concatenate(fs), np.concatenate(fo), np.concatenate(fp))


def render_sampling(settings: RenderSettings, scene: Scene | None = None) -> Sampling:
    """The :class:`Sampling` a render with these settings uses.

    RGB mode: the 3 channels; exact mode: the 1 nm grid itself (box, N = 301, or the size of
    ``settings.wavelengths``); spectral mode: N samples with the chosen placement
    (scene-adaptive placements are built from ``scene``'s light spectrum,
    :func:`engine.tables.scene_light_spectrum`). Every one over ``settings.wavelengths``.
    """
    wavelengths = settings.wavelengths
    try:
        if settings.mode == "rgb":
            if settings.rgb_space == DEFAULT_RGB_SPACE and settings.rgb_prefilter == "none":
                return rgb_sampling(settings.observer, wavelengths=wavelengths)  # today's RGB mode
            prefilter = None
            if settings.rgb_prefilter != "none":
                if scene is None:
                    raise SceneError("rgb_prefilter is built from the scene's lights; pass the scene")
                prefilter = prefilter_spectrum(scene, settings.rgb_prefilter, wavelengths)
            return rgb_sampling(settings.observer, settings.rgb_space, prefilter, wavelengths)
        if settings.mode == "exact":
            return make_sampling(wavelengths.size, "box", settings.observer, wavelengths=wavelengths)
        reference = None
        if settings.placement in SCENE_ADAPTIVE:
            if scene is None:
                raise SceneError(f"placement {settings.placement!r} is built from the scene's "
                                 "lights; pass the scene")
            reference = scene_light_spectrum(scene, wavelengths)
        return make_sampling(int(settings.samples), settings.placement, settings.observer, reference,
                             wavelengths)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def dominant_light(scene: Scene,
                   wavelengths: WavelengthRange | None = None) -> tuple[str, np.ndarray]:
    """The name and ``(301,)`` spectrum (over ``wavelengths``, default the scene's) of the
    light contributing most luminance to the white diffuser lit head-on (intensity × its constant attenuation factor; a point light whose
    attenuation depends on distance counts with its intensity), the ambient light included
    (as ``"ambient"``); the first of equals. SceneError for a scene with no light at all."""
    candidates = []
    for i, light in enumerate(scene.lights):
        f = constant_attenuation(light.attenuation) if light.type == "point" else 1.0
        candidates.append((light.intensity * (1.0 if f is None else f), -i, light.name, light.spectrum))
    if scene.ambient.intensity > 0:
        candidates.append((scene.ambient.intensity, -len(candidates), "ambient", scene.ambient.spectrum))
    candidates = [c for c in candidates if c[0] > 0]
    if not candidates:
        raise SceneError(f"{scene.name}: rgb_prefilter 'dominant': the scene has no light of "
                         "intensity > 0 to prefilter with")
    best = max(candidates, key=lambda c: (c[0], c[1]))
    return best[2], best[3].on(scene.render.wavelengths if wavelengths is None else wavelengths)


def prefilter_spectrum(scene: Scene, choice: str,
                       wavelengths: WavelengthRange | None = None) -> np.ndarray | None:
    """The ``(301,)`` illuminant (over ``wavelengths``, default the scene's) of
    ``rgb_prefilter = choice`` (:data:`PREFILTERS`, else the light named ``choice``;
    "ambient" is the ambient light). None for "none"."""
    wavelengths = scene.render.wavelengths if wavelengths is None else wavelengths
    builder = PREFILTERS.get(choice)
    if builder is not None:
        return builder(scene, wavelengths)
    for light in scene.lights:
        if light.name == choice:
            return light.spectrum.on(wavelengths)
    if choice == "ambient":
        return scene.ambient.spectrum.on(wavelengths)
    names = [l.name for l in scene.lights]
    raise SceneError(f"{scene.name}: rgb_prefilter {choice!r}: no light of that name; expected "
                     "'none', 'dominant', 'ambient' or one of the scene's lights: "
                     + (", ".join(repr(n) for n in names) or "(none)"))


PREFILTERS: dict[str, Callable[[Scene, WavelengthRange], np.ndarray | None]] = {
    "none": lambda scene, wavelengths: None,
    "dominant": lambda scene, wavelengths: dominant_light(scene, wavelengths)[1],
}
"""RGB prefilter choices by name: ``builder(scene, wavelengths) -> (301,) illuminant or None``
(over the range); any other value of ``rgb_prefilter`` is a light's name."""


def _check_rgb_strategy(scene: Scene, settings: RenderSettings) -> None:
    """SceneError naming the option when an RGB strategy is asked for outside RGB mode."""
    if settings.mode == "rgb":
        return
    for key, default in (("rgb_space", DEFAULT_RGB_SPACE), ("rgb_prefilter", "none")):
        value = getattr(settings, key)
        if value != default:
            raise SceneError(f"{scene.name}: --{key.replace('_', '-')} {value!r} (render.{key}) "
                             f"applies to --mode rgb only; this render is in {settings.mode} mode")


def render(scene: Scene, *, spectrum: bool = False, terms: Any = None,
           per_pixel_samples: bool = False, out: RenderResult | None = None,
           **overrides: Any) -> RenderResult:
    """Render ``scene``.

    Parameters
    ----------
    scene
        From :func:`engine.load_scene` or built from the dataclasses in :mod:`engine.scene`.
    spectrum
        Keep the per-pixel spectrum (``result.spectrum``); spectral and exact mode only.
        Without it no N-wide framebuffer is allocated.
    per_pixel_samples
        Shade the N samples at every pixel and integrate XYZ there, as a scene with
        transmitting materials must, without keeping the spectrum (spectral and exact mode).
        The image is the same up to float rounding; what differs is the cost, which grows
        with N here, while an XYZ-only render contracts the spectra once per frame and costs
        the same at every N. ``spectrashade sweep`` times it.
    out
        A previous result of a render of the same size (and N, for the spectrum) whose
        arrays are written again instead of new ones: ``xyz``, ``rgb``, ``spectrum`` (with
        ``spectrum=True``), ``object_id`` and ``mask``; the returned result holds those same
        array objects, and ``out`` must not be used as the old image afterwards. A fresh
        (H, W, N) buffer costs a page fault per 4 KiB on its first write, every frame; a
        reused one does not (docs/benchmarks.md). The bits are those of a fresh render.
        Per-term results (``terms``) are always new. A SceneError names the array whose
        shape, dtype or layout does not fit. Without ``out``, a render still writes into the
        arrays of one of this thread's last two results when nothing refers to them any
        more (:mod:`engine.buffers`; :func:`engine.free_buffers` drops them).
    **overrides
        Like the command-line flags: ``mode`` ("spectral", "rgb", "exact"), ``samples`` (1–301
        or "auto"), ``target_de`` (for "auto"), ``placement`` ("box", "midpoint",
        "prefiltered"), ``width``, ``height``, ``shading``, ``specular``, ``white_balance``,
        ``achromatic``, ``observer``, ``sensor`` (a colour-science camera name, ``{"csv": ...}``
        or a :class:`spectra.sensors.Sensor`: camera RGB instead of XYZ). None keeps the
        scene's value. How the result is written
        (``display``, ``exposure``, ``gamma``, ``log_min``, ``exr_layout``, ``half``) is not
        the render's: the result carries the scene's :class:`~engine.scene.OutputSettings`,
        and :func:`engine.output.save_result` takes overrides of them.
    terms
        Per-term outputs (AOVs): a comma-separated string or a sequence of tokens
        (``"ambient,diffuse,specular"``, ``"diffuse:key"``, ``"lights"``; :mod:`engine.terms`),
        returned in ``result.terms``. Each costs one more shading pass over the same
        G-buffer; None (the default) does no extra work, an empty list is an error.

    Raises :class:`SceneError` for bad settings, a light no sample sees, or a render that
    would not fit in memory.

    The stages, each one call: settings → wavelength sampling → channel tables → vertex
    stage → visibility (G-buffer) → flat faces and Gouraud vertices → pixels → colour.
    """
    clock = _Stopwatch()
    check_scene(scene)
    check_cache()
    set_up_numba()
    settings, scene, notes = _settings_stage(scene, overrides, spectrum, per_pixel_samples)
    ahead = compile_ahead.start(scene, spectrum, overrides)
    if ahead is not None:
        compile_ahead.compile_parent_share(scene, spectrum, overrides)
    try:
        return _render(scene, settings, notes, spectrum, terms, clock, ahead, per_pixel_samples, out)
    finally:
        if ahead is not None:
            ahead.close()


def _render(scene: Scene, settings: RenderSettings, notes: list[str], spectrum: bool, terms: Any,
            clock: _Stopwatch, ahead: compile_ahead.Worker | None, per_pixel_samples: bool,
            out: RenderResult | None) -> RenderResult:
    """:func:`render` after its settings stage; ``ahead`` is compiling the shading pass."""
    layers = None
    if terms is not None:
        from .terms import parse_terms

        layers = parse_terms(terms, scene)
    sampling = render_sampling(settings, scene)
    if out is not None:
        reuse = _reusable(out, scene, settings, sampling, spectrum)
    else:  # this thread's arrays of an earlier result nothing refers to any more, if any
        kept = released_outputs(settings.height, settings.width, sampling.n if spectrum else 0,
                                settings.sensor is None)
        reuse = None if kept is None else _Reuse(*kept)
    entries = light_entries(scene)
    tables, material_names = _tables_stage(scene, sampling, spectrum or per_pixel_samples, entries,
                                           settings.sensor)
    textured = bool(scene_textures(scene))
    if textured:
        if layers:
            raise SceneError(f"{scene.name}: --terms: per-term outputs of scenes with textured "
                             "materials are not supported yet")
        texture_tables = _texture_tables_stage(scene, sampling, spectrum or per_pixel_samples, entries,
                                               settings.sensor,
                                               material_names)
    _check_memory(settings, tables.background.shape[0], scene)
    clock.lap("tables")
    geometry, camera, view = _vertex_stage(scene, settings, material_names)
    clock.lap("vertex")
    surfaces, layered, unseen = _visibility_stage(scene, geometry, camera, settings,
                                                  material_names, tables)
    polygons = _polygon_stage(scene, settings, material_names, geometry, camera)
    if layered:
        notes.append(f"{layered} pixels see more than {MAX_LAYERS} transmitting surfaces in front "
                     f"of the nearest opaque one; the farther ones were left out (dropped)")
    clock.lap("raster")
    plan = shadow_plan(scene, settings)
    lights, materials = light_bundle(scene, entries, plan), material_bundle(scene, material_names)
    occluders = _occluders_stage(scene, settings, material_names, tables, lights)
    occluders = _kt_texture_stage(scene, sampling, spectrum or per_pixel_samples, material_names,
                                  geometry, camera, occluders)
    clock.lap("shadows")
    face_polygon = _scene_meshes(scene, settings,
                                 {n: i for i, n in enumerate(material_names)}).face_polygon
    if ahead is not None:
        ahead.wait_points()  # the worker compiles the flat and Gouraud points' kernel first
    colours, clamped = _point_stage(geometry, view, lights, materials, tables, occluders,
                                    face_polygon, unseen)
    texturing = None
    if textured:
        texturing, more = _texturing_stage(scene, geometry, camera, view, lights, materials,
                                           tables, occluders, texture_tables, sampling.n,
                                           face_polygon)
        clamped += more
    frame = _new_frame(settings, sampling, tables, colours, spectrum, surfaces.layer_face.shape[0],
                       textured, reuse,
                       (texturing, texel_max(texture_tables)) if textured else None)
    if ahead is not None:
        ahead.wait()  # then the call below loads the kernel it compiled
    clamped += shade_pixels(surfaces, geometry, colours, polygons, view, lights, materials, tables,
                            occluders, frame, *feature_bundles(full_shading(scene), tables,
                                                               texturing))
    clock.lap("shade")
    xyz, rgb, white = _colour_stage(scene, settings, frame)
    if reuse is not None and rgb is not reuse.rgb and reuse.rgb is not None:
        np.copyto(reuse.rgb, rgb)  # a display transform made a new array: into the caller's
        rgb = reuse.rgb
    if clamped:
        notes.append(f"{int(clamped)} values beyond the float32 range (±{FLOAT32_MAX:.3g}) or NaN "
                     "were clamped")
    clock.lap("colour")
    mask = _covered(surfaces, None if reuse is None else reuse.mask)
    term_results: dict[str, RenderResult] = {}
    if layers:
        term_results = _terms_stage(layers, scene, settings, sampling, tables, entries.source,
                                    (surfaces, geometry, view, occluders, face_polygon, polygons),
                                    lights, materials, spectrum, mask, frame.object_id)
        clock.lap("terms")
    remember_outputs(Outputs(xyz, rgb, frame.spectrum if spectrum else None, frame.object_id,
                             mask))
    return RenderResult(xyz=xyz, rgb=rgb, spectrum=frame.spectrum if spectrum else None,
                        wavelengths=np.array(sampling.wavelengths), mask=mask,
                        object_id=frame.object_id, timings=clock.timings(), settings=settings,
                        sampling=sampling, notes=notes, output=scene.output, adopted_white=white,
                        terms=term_results)


def shading_arguments(scene: Scene, spectrum: bool = False, **overrides: Any) -> tuple:
    """The arguments :func:`render` passes the shading pass
    (:func:`~engine.kernels.shading.shade_pixels`) for ``scene`` with these settings, with
    the same numba types and no content: a 1×1 image that shows no surface, no occluders, no
    flat or Gouraud colours. Calling the kernel with them compiles (or loads) the one
    specialisation a render runs, and does nothing else (:mod:`engine.compile_ahead` does
    so in a worker process while a cold-cache render compiles the other kernels)."""
    return kernel_arguments(scene, spectrum, **overrides)[1]


def kernel_arguments(scene: Scene, spectrum: bool = False,
                     **overrides: Any) -> tuple[tuple | None, tuple]:
    """``(points, shading)``: the arguments :func:`render` passes
    :func:`~engine.kernels.shading.shade_points` (no points; None when the scene has no flat
    or Gouraud face, so the render never calls it) and the shading pass
    (:func:`shading_arguments`), with the numba types of the render's own calls."""
    settings, scene, _ = _settings_stage(scene, dict(overrides, width=1, height=1), spectrum)
    sampling = render_sampling(settings, scene)
    entries = light_entries(scene)
    tables, material_names = _tables_stage(scene, sampling, spectrum, entries, settings.sensor)
    meshes = _scene_meshes(scene, settings, {name: i for i, name in enumerate(material_names)})
    camera = camera_frame(scene.camera, 1, 1)
    view = View(np.ascontiguousarray(camera.eye), np.ascontiguousarray(camera.view_direction()),
                bool(camera.perspective))
    geometry = Geometry(meshes.positions, meshes.vertex_normals, meshes.faces, meshes.face_normals,
                        meshes.face_material, meshes.face_shading,
                        np.zeros(meshes.faces.shape[0], dtype=np.bool_), meshes.face_object)
    surfaces = Surfaces(np.full((1, 1), -1, dtype=np.int32), np.zeros((1, 1, 2)),
                        np.zeros((0, 1, 1), np.int32), np.zeros((0, 1, 1, 2)))
    channels = tables.background.shape[0]
    colours = PointColours(np.zeros((0, channels), dtype=np.float32),
                           np.zeros((2, 0, channels), dtype=np.float32))
    lights = light_bundle(scene, entries, shadow_plan(scene, settings))
    materials = material_bundle(scene, material_names)
    frame = _new_frame(settings, sampling, tables, colours, spectrum,
                       textured=bool(scene_textures(scene)))
    polygons = _polygon_stage(scene, settings, material_names, geometry, camera)
    occluders = no_occluders(channels)
    points = None
    if (meshes.face_shading != PHONG).any():
        none = np.zeros((0, 3))
        face = np.zeros(0, dtype=np.int64)
        points = (Points(none, none, np.zeros(0, dtype=np.int32), none, none, face, face), view,
                  lights, materials, tables, occluders, np.zeros((0, channels), dtype=np.float32),
                  transmittances(tables))
    return points, (surfaces, geometry, colours, polygons, view, lights, materials, tables,
                    occluders, frame, *feature_bundles(full_shading(scene), tables))


def _terms_stage(layers, scene: Scene, settings: RenderSettings, sampling: Sampling,
                 tables: ChannelTables, source: np.ndarray, scene_state: tuple, lights: Lights,
                 materials: Materials, spectrum: bool, mask: np.ndarray,
                 object_id: np.ndarray) -> dict[str, RenderResult]:
    """One result per layer: the shading pass again over the same G-buffer, geometry, viewer
    and occluders (``scene_state``), with the tables of the other terms zeroed
    (:func:`engine.terms.term_tables`; the equation is linear in them, so the layers sum to
    the image), each with only the light entries it needs (``source``: entry → scene light)."""
    from .terms import term_inputs

    surfaces, geometry, view, occluders, face_polygon, polygons = scene_state
    out: dict[str, RenderResult] = {}
    for term in layers:
        start = time.perf_counter()
        t, t_lights, t_materials = term_inputs(tables, lights, materials, term, source)
        colours, clamped = _point_stage(geometry, view, t_lights, t_materials, t, occluders,
                                        face_polygon)
        frame = _new_frame(settings, sampling, t, colours, spectrum, surfaces.layer_face.shape[0])
        clamped += shade_pixels(surfaces, geometry, colours, polygons, view, t_lights, t_materials,
                                t, occluders, frame, *feature_bundles(full_shading(scene), t))
        xyz, rgb, white = _colour_stage(scene, settings, frame)
        notes = [f"{int(clamped)} values beyond the float32 range were clamped"] if clamped else []
        out[term.name] = RenderResult(
            xyz=xyz, rgb=rgb, spectrum=frame.spectrum if spectrum else None,
            wavelengths=np.array(sampling.wavelengths), mask=mask, object_id=object_id,
            timings={"total": time.perf_counter() - start}, settings=settings, sampling=sampling,
            notes=notes, output=scene.output, adopted_white=white)
    return out


class _Stopwatch:
    """Seconds per stage of a render, and the total."""

    def __init__(self) -> None:
        self.start = self.last = time.perf_counter()
        self.laps: dict[str, float] = {}

    def lap(self, stage: str) -> None:
        now = time.perf_counter()
        self.laps[stage] = now - self.last
        self.last = now

    def timings(self) -> dict[str, float]:
        return {**self.laps, "total": time.perf_counter() - self.start}


def _settings_stage(scene: Scene, overrides: dict[str, Any], spectrum: bool,
                    per_pixel_samples: bool = False) -> tuple[RenderSettings, Scene, list[str]]:
    """The settings in force, the scene with the specular override applied, and notes (the
    N chosen by ``samples = "auto"``)."""
    settings = effective_settings(scene, **overrides)
    if (settings.observer != scene.render.observer
            or settings.wavelengths != scene.render.wavelengths):  # tables, white, auto read them there
        scene = dataclasses.replace(scene, render=dataclasses.replace(
            scene.render, observer=settings.observer, wavelengths=settings.wavelengths))
    if spectrum and settings.mode == "rgb":
        raise spectral_output_error(scene.name)
    if per_pixel_samples and settings.mode == "rgb":
        raise SceneError(f"{scene.name}: per_pixel_samples needs spectral or exact mode; RGB mode "
                         "shades its 3 channels at every pixel already")
    if settings.sensor is not None:
        _check_sensor(scene, settings)
    _check_rgb_strategy(scene, settings)
    if settings.specular is not None:
        scene = dataclasses.replace(scene, materials={
            k: dataclasses.replace(m, specular=settings.specular) for k, m in scene.materials.items()})
    notes: list[str] = scene_notes(scene)
    if settings.sensor is not None and settings.sensor.extended:
        notes.append(f"sensor {settings.sensor.name!r}: sensitivities extended over "
                     f"{settings.sensor.extended} with their end values (as colour-science extrapolates)")
    extended: dict[str, list[str]] = {}
    for where, how in extended_spectra(scene):
        extended.setdefault(how, []).append(where)
    for how, where in extended.items():
        notes.append(f"{len(where)} spectra extended with their end values (as colour-science "
                     f"extrapolates), {how}: " + ", ".join(where))
    if settings.mode == "spectral" and settings.samples == "auto":
        from .tools.autosample import choose_sampling

        choice = choose_sampling(scene, settings.target_de)
        settings = dataclasses.replace(settings, samples=choice.samples, placement=choice.placement)
        notes.append(f"samples auto: N={choice.samples} {choice.placement} (estimated worst term "
                     f"ΔE2000 {choice.estimate:.3f} <= target {settings.target_de:g})")
    return settings, scene, notes


def extended_spectra(scene: Scene) -> list[tuple[str, str]]:
    """(where, how) of every spectrum of ``scene`` whose data stop short of the scene's
    ``render.wavelengths`` and is extended there with its end values
    (:meth:`spectra.Spectrum.extension`): lights, the ambient light (when it is on), the
    materials objects use, the background and the white, in that order."""
    wavelengths = scene.render.wavelengths
    items = [(f"light {l.name!r}.spectrum", l.spectrum) for l in scene.lights]
    if scene.ambient.intensity > 0:
        items.append(("ambient.spectrum", scene.ambient.spectrum))
    used = {o.material for o in scene.objects}
    for name, m in scene.materials.items():
        if name in used:
            items += [(f"material.{name}.{k}", getattr(m, k)) for k in ("kd", "ks", "ka", "kt")]
    items.append(("render.background", scene.render.background))
    if scene.render.white is not None:
        items.append(("render.white", scene.render.white))
    out = []
    for where, spectrum in items:
        how = spectrum.extension(wavelengths)
        if how:
            out.append((f"{where} ({spectrum.label})", how))
    return out


def _check_sensor(scene: Scene, settings: RenderSettings) -> None:
    """SceneError for what a camera-RGB render cannot do."""
    name = settings.sensor.name
    if not settings.wavelengths.is_default:
        raise SceneError(f"{scene.name}: render.sensor {name!r}: a camera sensor renders over "
                         f"400–700 nm only (its sensitivities and normalisation are defined "
                         f"there); render.wavelengths is {settings.wavelengths}")
    if settings.mode == "rgb":
        raise SceneError(f"{scene.name}: render.sensor {name!r}: a camera sensor needs --mode "
                         "spectral or exact; RGB mode has no spectra to integrate against the "
                         "camera's sensitivities")
    for key in ("white_balance", "achromatic"):
        if getattr(settings, key):
            raise SceneError(f"{scene.name}: render.sensor {name!r}: {key} applies to XYZ; a "
                             "sensor render writes the camera's raw RGB (balance it in the "
                             "camera transform under test)")


def _tables_stage(scene: Scene, sampling: Sampling, spectrum: bool, entries: LightEntries,
                  sensor: Any = None) -> tuple[ChannelTables, tuple[str, ...]]:
    """The channel tables: the N samples in RGB mode (N = 3), else XYZ (camera RGB with a
    sensor: its weights replace the XYZ weights), after the N samples when the per-pixel
    spectrum is kept or a material transmits (:mod:`engine.tables`)."""
    try:
        weights = None
        if sensor is not None:
            from spectra.sensors import sensor_weights

            weights = sensor_weights(sampling, sensor)
        return build_tables(scene, sampling, table_layout(scene, sampling, spectrum), entries,
                            weights)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def _texture_tables_stage(scene: Scene, sampling: Sampling, spectrum: bool, entries: LightEntries,
                          sensor: Any, names: tuple[str, ...]) -> TextureTables:
    """The textured coefficients' tables (:func:`engine.tables.build_texture_tables`) in the
    layout and contraction of :func:`_tables_stage`."""
    try:
        weights = None
        if sensor is not None:
            from spectra.sensors import sensor_weights

            weights = sensor_weights(sampling, sensor)
        return build_texture_tables(scene, sampling, table_layout(scene, sampling, spectrum), names,
                                    entries, weights)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def full_shading(scene: Scene) -> bool:
    """Whether a render of ``scene`` runs the full specialisation of the shading pass (some
    material an object uses is textured or transmits) or the lean one, whose feature bundles
    are None and which leaves the code of textures and transmission out
    (:func:`feature_bundles`; docs/design.md, "Compiled once")."""
    return bool(scene_textures(scene)) or scene_transmits(scene)


def scene_directed_lights(scene: Scene) -> bool:
    """Whether a render of ``scene`` has a spot light or an area light, so that its
    :class:`~engine.kernels.lighting.Lights` bundle's ``directed`` is True and its kernels are
    the specialisation with the spot and area-sample code (:func:`light_bundle`)."""
    return any(light.type in ("spot", "area") for light in scene.lights)


def feature_bundles(full: bool, tables: ChannelTables,
                    texturing: Texturing | None = None) -> tuple[Texturing | None, np.ndarray | None]:
    """The last two arguments of :func:`~engine.kernels.shading.shade_pixels`, ``(texturing,
    kt)``: ``(None, None)`` for the lean specialisation; for the full one the render's
    :class:`~engine.kernels.texturing.Texturing` (:func:`no_texturing` without textures) and
    the materials' transmittances ``tables.transmit`` (no rows without transmission)."""
    if not full:
        return None, None
    return (no_texturing() if texturing is None else texturing), tables.transmit


def transmittances(tables: ChannelTables) -> np.ndarray | None:
    """The ``kt`` argument of :func:`~engine.kernels.shading.shade_points`: the materials'
    transmittances ``tables.transmit`` in a render with transmitting materials, None in one
    without (the filters' code is then left out of the compiled kernel)."""
    return tables.transmit if tables.transmit.shape[0] else None


def _scene_uvs(scene: Scene) -> np.ndarray:
    """(V, 2) the objects' texture coordinates, concatenated like their vertices (0 where a
    mesh has none: no textured material uses it, :func:`~engine.scene.check_scene`)."""
    parts = [o.mesh.uvs if o.mesh.uvs is not None else np.zeros((o.mesh.vertices.shape[0], 2))
             for o in scene.objects]
    return np.ascontiguousarray(np.concatenate(parts) if parts else np.zeros((0, 2)), dtype=np.float64)


def uv_maps(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray, camera: CameraFrame,
            use: np.ndarray) -> np.ndarray:
    """``(F, 9)`` per face the 3×3 matrix G (row-major) with (u·q, v·q, q) = G · (x, y, 1) at
    raster point (x, y) of the face's plane: G = [u; v; 1] · adj(H), H's columns the vertices'
    homogeneous raster coordinates (x·w, y·w, w), w the depth (1 for an orthographic camera).
    adj(H) ∝ H⁻¹ takes (x, y, 1) to the barycentrics up to a factor, which the ratio u = u·q/q
    cancels; no division, so vertices behind the camera are fine. Scaled per face to a largest
    entry of 1. Zero for faces not in ``use`` (F,) bool."""
    out = np.zeros((faces.shape[0], 9))
    idx = np.nonzero(use)[0]
    if idx.size == 0:
        return out
    cam = camera.to_camera(positions[faces[idx]].reshape(-1, 3)).reshape(-1, 3, 3)
    x, y, z = cam[..., 0], cam[..., 1], cam[..., 2]
    half_w, half_h = 0.5 * camera.width, 0.5 * camera.height
    if camera.perspective:
        h = np.stack([half_w * (camera.scale_x * x + z), half_h * (z - camera.scale_y * y), z], axis=1)
    else:
        one = np.ones_like(x)
        h = np.stack([half_w * (camera.scale_x * x + one), half_h * (one - camera.scale_y * y), one],
                     axis=1)
    c0, c1, c2 = h[:, :, 0], h[:, :, 1], h[:, :, 2]  # columns: the three vertices
    adj = np.stack([cross_rows(c1, c2), cross_rows(c2, c0), cross_rows(c0, c1)], axis=1)
    uv = uvs[faces[idx]]  # (n, 3 vertices, 2)
    rows = np.stack([uv[:, :, 0], uv[:, :, 1], np.ones(uv.shape[:2])], axis=1)
    g = (rows @ adj).reshape(-1, 9)
    big = np.abs(g).max(axis=1, keepdims=True)
    out[idx] = np.divide(g, big, out=np.zeros_like(g), where=big > 0)
    return out


def _slot_tables(tables: ChannelTables, tt: TextureTables, term: int, k: int) -> ChannelTables | None:
    """``tables`` with every product zero but term ``term``'s basis channel ``k`` of the
    textured materials (the coefficient-1 products for spectral textures, k = 0), or None
    when no material has that slot."""
    a, d, s = (np.zeros_like(t) for t in (tables.ambient, tables.diffuse, tables.specular))
    used = False
    for m in range(tt.material_texture.shape[0]):
        ti = tt.material_texture[m, term]
        if ti < 0:
            continue
        spectral = tt.textures[ti].kind == "spectral"
        if spectral and k > 0:
            continue
        used = True
        b = tt.material_basis[m]
        if term == 0:
            a[m] = tt.unit_ambient if spectral else tt.basis_ambient[b, k]
        else:
            (d if term == 1 else s)[m] = tt.unit_lights if spectral else tt.basis_lights[b, term - 1, :, k]
    return tables._replace(ambient=a, diffuse=d, specular=s) if used else None


def _material_lod(tt: TextureTables) -> np.ndarray:
    """(M,) bool: the material has a trilinear texture (its pixels need UV derivatives)."""
    trilinear = np.array([t.filter == "trilinear" for t in tt.textures] + [False])
    return np.ascontiguousarray(((tt.material_texture >= 0)
                                 & trilinear[tt.material_texture]).any(axis=1))


def texel_max(tt: TextureTables) -> float:
    """The largest texel magnitude of the render's textures, in the channels the kernels read:
    an RGB texture's own (computed once per texture, :meth:`~engine.textures.Texture.texel_max`),
    a spectral texture's over its levels resampled to the render's sampling."""
    return max((tex.texel_max() if tex.kind == "rgb" else levels_max(levels)
                for tex, levels in zip(tt.textures, tt.texels)), default=0.0)


def texel_store(textures: list, texels: list) -> tuple:
    """The kernels' texel store of ``textures`` with mip levels ``texels`` (per texture a
    tuple of (h, w, K) float32 levels), the fields ``texels`` … ``tex_transform`` of
    :class:`~engine.kernels.texturing.Texturing`: every level flattened into one float32
    array, per level its offset, width and height, per texture its first level, number of
    levels, channels, wrap, filter, kind and (su, sv, ou, ov)."""
    levels = [level for chain in texels for level in chain]
    sizes = np.array([level.size for level in levels], dtype=np.int64)
    n_levels = np.array([len(t) for t in texels], dtype=np.int64)
    i64 = partial(np.array, dtype=np.int64)
    # an RGB texture's levels are its own (engine.tables.texture_levels): flattened once
    flats = [tex.flat() if chain is tex.levels else flat_levels(chain)
             for tex, chain in zip(textures, texels)]
    return (flats[0] if len(flats) == 1 else np.concatenate(flats),
            np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64),
            i64([level.shape[1] for level in levels]), i64([level.shape[0] for level in levels]),
            np.concatenate([[0], np.cumsum(n_levels)[:-1]]).astype(np.int64), n_levels,
            i64([t[0].shape[2] for t in texels]),
            i64([WRAPS.index(t.wrap) for t in textures]),
            i64([FILTERS.index(t.filter) for t in textures]),
            np.array([t.kind == "spectral" for t in textures], dtype=np.bool_),
            np.array([[*t.scale, *t.offset] for t in textures], dtype=np.float64).reshape(-1, 4))


def _kt_texture_stage(scene: Scene, sampling: Sampling, spectrum: bool, names: tuple[str, ...],
                      geometry: Geometry, camera: CameraFrame, occluders: Occluders) -> Occluders:
    """``occluders`` with the textured transmittances of the scene (the ``kt_*`` fields of
    :class:`~engine.kernels.visibility.Occluders`; :func:`engine.tables.build_transmittance_textures`),
    or unchanged when no material an object uses has one. The shadow rays look them up at
    their hits and the shading pass at the transmitting layers."""
    kt = build_transmittance_textures(scene, sampling, table_layout(scene, sampling, spectrum),
                                      names)
    if kt is None:
        return occluders
    uvs = _scene_uvs(scene)
    textured_face = (kt.kt_texture >= 0)[geometry.face_material]
    texels, *per_level, first, n_levels, channels, wrap, filters, spectral, transform = \
        texel_store(kt.textures, kt.texels)
    fields = KtTextures(np.ascontiguousarray(kt.kt_texture), kt.kt_basis, texels,
                        np.ascontiguousarray(np.stack(per_level), dtype=np.int64),
                        np.ascontiguousarray(np.stack([first, n_levels, channels, wrap, filters,
                                                       spectral.astype(np.int64)])),
                        transform, uvs,
                        uv_maps(geometry.positions, geometry.faces, uvs, camera, textured_face))
    return occluders._replace(**fields._asdict())


def _texturing_stage(scene: Scene, geometry: Geometry, camera: CameraFrame, view: View,
                     lights: Lights, materials: Materials, tables: ChannelTables,
                     occluders: Occluders, tt: TextureTables, n_samples: int,
                     face_polygon: np.ndarray) -> tuple[Texturing, int]:
    """The :class:`~engine.kernels.texturing.Texturing` of the render: texels of every mip
    level, the lookup options, the per-face UV maps, and the coefficients Q of flat faces and
    Gouraud vertices of textured materials (each slot the equation with only that slot's
    products: lighting evaluated once per face or vertex, :func:`_point_stage`). Also returns
    how many values were clamped."""
    channels = tables.background.shape[0]
    textured_material = (tt.material_texture >= 0).any(axis=1)
    textured_face = textured_material[geometry.face_material]
    flat = textured_face & (geometry.face_shading == FLAT)
    gouraud = textured_face & (geometry.face_shading == GOURAUD)
    n_faces, n_vertices = geometry.faces.shape[0], geometry.positions.shape[0]
    face_row = np.full(n_faces, -1, dtype=np.int64)
    face_row[flat] = np.arange(int(flat.sum()))
    verts = np.unique(geometry.faces[gouraud])
    vertex_row = np.full(n_vertices, -1, dtype=np.int64)
    vertex_row[verts] = np.arange(verts.size)
    face_colours = np.zeros((int(flat.sum()), SLOTS, channels))
    vertex_colours = np.zeros((2, verts.size, SLOTS, channels))
    clamped = 0
    if flat.any() or gouraud.any():
        shading = np.where(flat, FLAT, np.where(gouraud, GOURAUD, PHONG)).astype(np.int8)
        points_only = geometry._replace(face_shading=shading)
        for term in range(3):
            for k in range(3):
                slot = _slot_tables(tables, tt, term, k)
                if slot is None:
                    continue
                cols, more = _point_stage(points_only, view, lights, materials, slot, occluders,
                                          face_polygon)
                clamped += more
                if flat.any():
                    face_colours[:, 3 * term + k] = cols.face[flat]
                if verts.size:
                    vertex_colours[:, :, 3 * term + k] = cols.vertex[:, verts]
    texturing = Texturing(
        True, *texel_store(tt.textures, tt.texels),
        np.ascontiguousarray(tt.material_texture), _material_lod(tt),
        np.ascontiguousarray(tt.material_basis),
        tt.basis_ambient, tt.basis_lights, tt.unit_ambient, tt.unit_lights, int(n_samples),
        _scene_uvs(scene), uv_maps(geometry.positions, geometry.faces, _scene_uvs(scene), camera,
                                   textured_face),
        face_row, face_colours, vertex_row, vertex_colours)
    return texturing, int(clamped)


def _vertex_stage(scene: Scene, settings: RenderSettings,
                  material_names: tuple[str, ...]) -> tuple[Geometry, CameraFrame, View]:
    """The scene's meshes for the kernels (with which faces are seen from behind), the
    camera frame and the viewer."""
    meshes = _scene_meshes(scene, settings, {name: i for i, name in enumerate(material_names)})
    camera = camera_frame(scene.camera, settings.width, settings.height)
    view = View(np.ascontiguousarray(camera.eye), np.ascontiguousarray(camera.view_direction()),
                bool(camera.perspective))
    small = meshes.faces.shape[0] < NUMPY_BELOW
    face_back = (back_facing_numpy if small else back_facing)(
        meshes.positions, meshes.faces, meshes.face_normals, view)
    geometry = Geometry(meshes.positions, meshes.vertex_normals, meshes.faces, meshes.face_normals,
                        meshes.face_material, meshes.face_shading, face_back, meshes.face_object)
    return geometry, camera, view


def _visibility_stage(scene: Scene, geometry: Geometry, camera: CameraFrame, settings: RenderSettings,
                      material_names: tuple[str, ...],
                      tables: ChannelTables) -> tuple[Surfaces, int, np.ndarray | None]:
    """What each pixel shows: the G-buffer of the nearest opaque surface (face id (H, W) int32
    and barycentrics (H, W, 2) of each pixel centre, in this thread's kept arrays,
    :func:`~engine.buffers.gbuffer`) and, in a scene with transmitting materials, the
    transmitting layers in front of it, nearest first (up to :data:`MAX_LAYERS`, found by casting the pixels' view
    rays against a BVH of the transmitting faces). Also returns how many pixels had more, and
    the faces no pixel can show (:func:`unseen_faces`)."""
    cam_coords = _camera_space(camera, geometry.positions)
    hidden = hidden_back_faces(scene, cam_coords, geometry.face_back, camera.near)
    transmit = None
    if tables.transmit.shape[0]:
        transmits = np.array([scene.materials[n].transmits for n in material_names])
        transmit = transmits[geometry.face_material]
    unseen = unseen_faces(hidden, transmit)
    if transmit is not None:  # drawn as layers, not into the G-buffer
        hidden = transmit if hidden is None else hidden | transmit
    affine = settings.interpolation == "affine"
    face_id, bary, _ = rasterize(cam_coords, geometry.faces, camera.projection(), depth=False,
                                 skip=hidden, out=gbuffer(settings.height, settings.width),
                                 affine=affine)
    if transmit is None or not transmit.any():
        return (Surfaces(face_id, bary, np.zeros((0, 1, 1), np.int32), np.zeros((0, 1, 1, 2))), 0,
                unseen)
    meshes = _scene_meshes(scene, settings, {name: i for i, name in enumerate(material_names)})
    bvh = meshes.transmit_bvh(transmit)
    transmitters = make_occluders(bvh, geometry.faces, geometry.face_material, tables.transmit,
                                  0.0, tables.background.shape[0])
    rays = CameraRays(np.ascontiguousarray(camera.eye), np.ascontiguousarray(camera.right),
                      np.ascontiguousarray(camera.up), np.ascontiguousarray(camera.forward),
                      bool(camera.perspective), float(camera.scale_x), float(camera.scale_y),
                      float(camera.near))
    layer_face, layer_bary = layer_buffers(settings.height, settings.width, MAX_LAYERS)
    over = view_layers(transmitters, rays, face_id, bary, geometry.positions, geometry.faces,
                       layer_face, layer_bary)
    # layers that hold a face, without an (L, H, W) temporary (8 MB at 1080p, fresh pages
    # and a huge-page compaction stall of 0.3 s in some frames)
    used = sum(1 for layer in layer_face if layer.max() >= 0)
    if affine and camera.perspective:
        _affine_layers(layer_face[:used], layer_bary[:used], cam_coords, geometry.faces, camera.near)
    return Surfaces(face_id, bary, layer_face[:used], layer_bary[:used]), int(over), unseen


def _affine_layers(layer_face: np.ndarray, layer_bary: np.ndarray, cam_coords: np.ndarray,
                   faces: np.ndarray, near: float) -> None:
    """Turn the transmitting layers' perspective-correct barycentrics (they are found by ray
    casting) into the screen-space ones the rasterizer's affine mode gives: λ_i = b_i·d_i /
    Σ_j b_j·d_j with d_i the vertices' depths (b_i ∝ λ_i/d_i). In place; faces with a vertex
    in front of the near plane keep theirs (the rasterizer interpolates their clipped pieces
    instead)."""
    covered = layer_face >= 0
    f = layer_face[covered]
    depth = cam_coords[:, 2][faces[f]]  # (K, 3)
    keep = depth.min(axis=1) < near
    b = layer_bary[covered]
    lam = np.column_stack([1.0 - b[:, 0] - b[:, 1], b[:, 0], b[:, 1]]) * depth
    lam /= lam.sum(axis=1, keepdims=True)
    b[~keep] = lam[~keep, 1:]
    layer_bary[covered] = b


def _polygon_stage(scene: Scene, settings: RenderSettings, material_names: tuple[str, ...],
                   geometry: Geometry, camera: CameraFrame) -> Polygons:
    """What scanline Gouraud needs (:class:`~engine.kernels.shading.Polygons`): empty unless
    ``gouraud = "scanline"`` and some face is Gouraud-shaded."""
    if settings.gouraud != "scanline" or not np.any(geometry.face_shading == GOURAUD):
        return Polygons(np.zeros(0, np.int64), np.zeros(1, np.int64), np.zeros((0, 2), np.int64),
                        np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.bool_))
    meshes = _scene_meshes(scene, settings, {name: i for i, name in enumerate(material_names)})
    offsets, edges = meshes.polygon_boundaries()
    cam_coords = _camera_space(camera, geometry.positions)
    vxy, vkey = raster_positions(cam_coords, camera.projection())
    perspective_correct = camera.perspective and settings.interpolation == "perspective"
    viw = vkey if perspective_correct else np.ones(vkey.shape[0])
    in_front = (cam_coords[:, 2] >= camera.near) & np.isfinite(vxy).all(axis=1)
    # a polygon is usable when every vertex of its boundary is in front of the near plane
    bad_edge = ~(in_front[edges[:, 0]] & in_front[edges[:, 1]])
    poly_of_edge = np.repeat(np.arange(offsets.shape[0] - 1), np.diff(offsets))
    usable = np.ones(offsets.shape[0] - 1, dtype=np.bool_)
    usable[poly_of_edge[bad_edge]] = False
    return Polygons(meshes.face_polygon, offsets, edges, np.ascontiguousarray(vxy),
                    np.ascontiguousarray(viw), usable)


def _covered(surfaces: Surfaces, out: np.ndarray | None = None) -> np.ndarray:
    """(H, W) bool: pixels that show a surface, opaque or transmitting (into ``out``, if given)."""
    mask = np.greater_equal(surfaces.face_id, 0, out=out)
    if surfaces.layer_face.shape[0]:
        np.logical_or(mask, surfaces.layer_face[0] >= 0, out=mask)
    return mask


class _Reuse(NamedTuple):
    """The caller's arrays a render writes into (``render(..., out=previous)``); None: new."""

    xyz: np.ndarray | None
    rgb: np.ndarray | None
    spectrum: np.ndarray | None
    object_id: np.ndarray
    mask: np.ndarray


def _reusable(out: Any, scene: Scene, settings: RenderSettings, sampling: Sampling,
              spectrum: bool) -> _Reuse:
    """Check that ``out``'s arrays fit this render (shape, dtype, C-contiguous, writeable,
    not overlapping) and return them; SceneError naming the array otherwise."""
    if not isinstance(out, RenderResult):
        raise SceneError(f"{scene.name}: out: expected a RenderResult from an earlier render, got "
                         f"{type(out).__name__}")
    h, w = settings.height, settings.width
    wanted = {"xyz": ((h, w, 3), np.float32), "rgb": ((h, w, 3), np.float32),
              "object_id": ((h, w), np.int32), "mask": ((h, w), np.bool_)}
    if spectrum:
        wanted["spectrum"] = ((h, w, sampling.n), np.float32)
        if out.spectrum is None:
            raise SceneError(f"{scene.name}: out: the earlier result has no spectrum to reuse "
                             f"(spectrum=True needs one of shape {wanted['spectrum'][0]}); render "
                             "it with spectrum=True, or leave out out= once")
    arrays = {}
    for name, (shape, dtype) in wanted.items():
        a = getattr(out, name)
        if a is None and name == "xyz" and settings.sensor is not None:
            arrays[name] = None  # a camera-RGB result has no XYZ; none is needed
            continue
        if not isinstance(a, np.ndarray) or a.shape != shape or a.dtype != dtype:
            got = (f"{a.shape} {a.dtype}" if isinstance(a, np.ndarray) else type(a).__name__)
            raise SceneError(f"{scene.name}: out.{name}: this render needs a {shape} "
                             f"{np.dtype(dtype).name} array, the earlier result has {got} (a "
                             "different size, N or mode); render without out= for new arrays")
        if not (a.flags.c_contiguous and a.flags.writeable):
            raise SceneError(f"{scene.name}: out.{name}: expected a C-contiguous, writeable array")
        arrays[name] = a
    present = [a for a in arrays.values() if a is not None]
    for i, a in enumerate(present):
        for b in present[i + 1:]:
            if np.shares_memory(a, b):
                raise SceneError(f"{scene.name}: out: its arrays overlap in memory; each must "
                                 "be its own buffer")
    return _Reuse(arrays.get("xyz"), arrays["rgb"], arrays.get("spectrum"), arrays["object_id"],
                  arrays["mask"])


def _occluders_stage(scene: Scene, settings: RenderSettings, material_names: tuple[str, ...],
                     tables: ChannelTables, lights: Lights) -> Occluders:
    """What shadow rays are traced against: the BVH over the scene's faces (kept with the
    meshes), or nothing when no light casts shadows."""
    channels = tables.background.shape[0]
    if not lights.shadows.any():
        return no_occluders(channels)
    meshes = _scene_meshes(scene, settings, {name: i for i, name in enumerate(material_names)})
    face_filter = kt = None
    if tables.transmit.shape[0]:
        transmits = np.array([scene.materials[n].transmits for n in material_names])
        face_filter = np.where(transmits[meshes.face_material], meshes.face_material, -1)
        kt = tables.transmit
    return make_occluders(meshes.occluder_bvh(), meshes.faces, face_filter, kt, meshes.epsilon(),
                          channels)


def _point_stage(geometry: Geometry, view: View, lights: Lights, materials: Materials,
                 tables: ChannelTables, occluders: Occluders, face_polygon: np.ndarray,
                 unseen: np.ndarray | None = None) -> tuple[PointColours, int]:
    """Radiance of every flat polygon (:func:`flat_polygon_points`: once per polygon, at its
    area centroid with its Newell normal, turned towards the viewer; a triangle of a mesh
    without polygons is its own polygon, shaded at its centroid with its face normal), given
    to each of its faces, and at the Gouraud vertices; empty arrays where no face uses the
    model. Visibility is that of the shaded point (docs/design.md, "Shadows"):
    a polygon's shadow rays start ε off its plane and skip its faces, a vertex's start ε
    along its normal and skip the faces using it. Only faces a pixel can show are shaded
    (``unseen`` (F,) bool: faces none can, :func:`unseen_faces`; None: any), and a vertex on
    the side its faces show (0 for faces seen from the front, 1 from behind: what the pixel
    pass reads); the other colours stay 0. The points are shaded in :func:`spatial_order`,
    so that a packet's shadow rays start side by side. Also returns how many values were
    clamped to the float32 range."""
    channels = tables.background.shape[0]
    vertex_colour = np.zeros((2, 0, channels), dtype=np.float32)
    clamped = 0
    positions, faces = geometry.positions, geometry.faces
    eps = occluders.epsilon
    kt = transmittances(tables)
    flat_faces = geometry.face_shading == FLAT
    face_colour = np.zeros((faces.shape[0] if flat_faces.any() else 0, channels), dtype=np.float32)
    # a polygon's faces share its plane and object, so they are all unseen or none
    flat = np.nonzero(flat_faces if unseen is None else flat_faces & ~unseen)[0]
    if flat.size:
        centroids, normals, face, of_face = flat_polygon_points(geometry, view, face_polygon, flat)
        order = spatial_order(centroids)  # coherent packets of shadow rays, as for vertices
        centroids = np.ascontiguousarray(centroids[order])
        normals = np.ascontiguousarray(normals[order])
        face = face[order]
        of_face = np.argsort(order)[of_face]
        origins = np.ascontiguousarray(centroids + eps * normals) if eps else centroids
        none = np.full(face.size, -1, dtype=np.int64)
        out = np.empty((face.size, channels), dtype=np.float32)
        points = Points(centroids, normals, geometry.face_material[face], origins,
                        np.zeros_like(normals), face, none)
        polygon_occluders = occluders._replace(polygon=np.ascontiguousarray(face_polygon))
        clamped += shade_points(points, view, lights, materials, tables, polygon_occluders, out,
                                kt)
        face_colour[flat] = out[of_face]
    gouraud = geometry.face_shading == GOURAUD
    if gouraud.any():
        vertex_material = np.zeros(positions.shape[0], dtype=np.int32)
        vertex_material[faces[gouraud].ravel()] = np.repeat(geometry.face_material[gouraud], 3)
        vertex_colour = np.zeros((2, positions.shape[0], channels), dtype=np.float32)
        shown = gouraud if unseen is None else gouraud & ~unseen
        for side, sign in ((0, 1.0), (1, -1.0)):
            used = np.zeros(positions.shape[0], dtype=np.bool_)
            used[faces[shown & (geometry.face_back == (side == 1))].ravel()] = True
            if not used.any():
                continue
            # in space-filling-curve order, so that the shadow rays of a packet (consecutive
            # points) start side by side (their colours are scattered back by index)
            verts = np.flatnonzero(used)
            verts = verts[spatial_order(positions[verts])]
            at = np.ascontiguousarray(positions[verts])
            none = np.full(verts.size, -1, dtype=np.int64)
            normals = np.ascontiguousarray(sign * geometry.vertex_normals[verts])
            origins = np.ascontiguousarray(at + eps * normals) if eps else at
            out = np.empty((verts.size, channels), dtype=np.float32)
            points = Points(at, normals, vertex_material[verts], origins, np.zeros_like(normals),
                            none, verts.astype(np.int64))
            clamped += shade_points(points, view, lights, materials, tables, occluders, out, kt)
            vertex_colour[side, verts] = out
    return PointColours(face_colour, vertex_colour), int(clamped)


def unseen_faces(hidden: np.ndarray | None, transmit: np.ndarray | None) -> np.ndarray | None:
    """(F,) bool: faces no pixel can show, opaque or through a transmitting surface: the
    hidden back faces of closed objects (``hidden``, :func:`hidden_back_faces`) that are not
    themselves transmitting (``transmit`` (F,) bool, or None: none is; those are seen through
    their front faces); None if none."""
    if hidden is None or transmit is None:
        return hidden
    return hidden & ~transmit


def spatial_order(points: np.ndarray) -> np.ndarray:
    """The permutation (K,) int64 that sorts points (K, 3) along a Morton (Z-order) curve of
    their bounding box, 10 bits an axis: points close in the order are close in space."""
    if points.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    axes = np.ascontiguousarray(points.T)  # (3, K): numpy reduces rows faster than columns
    lo = axes.min(axis=1)
    span = axes.max(axis=1) - lo
    span[~(span > 0)] = 1.0
    q = np.clip((axes - lo[:, None]) * (1023.0 / span)[:, None], 0, 1023).astype(np.uint64)
    key = np.zeros(points.shape[0], dtype=np.uint64)
    for axis in range(3):  # each axis's 10 bits spread to every third bit (magic numbers)
        v = q[axis]
        v = (v | (v << np.uint64(16))) & np.uint64(0x030000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x0300F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x030C30C3)
        v = (v | (v << np.uint64(2))) & np.uint64(0x09249249)
        key |= v << np.uint64(axis)
    return np.argsort(key)  # any order of equal keys will do


def flat_polygon_points(geometry: Geometry, view: View, face_polygon: np.ndarray,
                        flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where and with which normal the flat faces ``flat`` (indices) are shaded: once per
    polygon (``face_polygon`` (F,), :class:`_Meshes`), as the lecture's flat shading does.

    A polygon of several triangles is shaded at its area centroid with its Newell normal
    n = normalise(Σ_t (v1 − v0) × (v2 − v0)) over its triangles, which equals Newell's sum
    Σ_i v_i × v_i+1 over its boundary (Newell 1972; the exact plane normal of a planar
    polygon, Newell's approximating plane for a non-planar one). The area
    centroid is Σ_t w_t c_t / Σ_t w_t over its triangles' centroids c_t, weighted by their
    areas projected on that plane, w_t = n · (v1 − v0) × (v2 − v0) (for a non-planar
    polygon: the centroid of the fan the file's polygon was cut into, which need not lie on
    its triangles); it is seen from behind when n · (eye − centroid) < 0 (n · view direction
    for an orthographic camera). A polygon of one triangle keeps its face normal, centroid
    (the mean of its corners) and facing, exactly as without polygons.

    Returns (K, 3) points and unit normals (turned towards the viewer, 0 where undefined),
    (K,) int64 one face of each polygon (the one its shadow rays skip with its polygon), and
    (len(flat),) int64 the row of each flat face's polygon."""
    positions, faces = geometry.positions, geometry.faces
    polygon = face_polygon[flat]
    if polygon.size < 2 or np.all(polygon[1:] > polygon[:-1]):  # every face its own polygon
        first = of_face = np.arange(flat.size)
        counts = np.ones(flat.size, dtype=np.int64)
    else:
        _, first, of_face, counts = np.unique(polygon, return_index=True, return_inverse=True,
                                              return_counts=True)
    of_face = of_face.ravel()
    face = flat[first].astype(np.int64)
    centroids = positions[faces[face]].mean(axis=1)
    normals = geometry.face_normals[face] * np.where(geometry.face_back[face], -1.0, 1.0)[:, None]
    multi = counts > 1
    if multi.any():
        member = multi[of_face]
        rows = of_face[member]
        tri = positions[faces[flat[member]]]
        cross = cross_rows(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        total = np.zeros((counts.size, 3))
        np.add.at(total, rows, cross)
        length = np.linalg.norm(total, axis=1)
        n = np.divide(total, length[:, None], out=np.zeros_like(total), where=length[:, None] > 0)
        w = np.einsum("ij,ij->i", cross, n[rows])
        weight = np.bincount(rows, weights=w, minlength=counts.size)
        mean = np.bincount(rows, minlength=counts.size)
        c = np.column_stack([np.bincount(rows, weights=w * tri[:, :, k].mean(axis=1),
                                         minlength=counts.size) for k in range(3)])
        plain = np.column_stack([np.bincount(rows, weights=tri[:, :, k].mean(axis=1),
                                             minlength=counts.size) for k in range(3)])
        ok = weight > 0
        c = np.where(ok[:, None], c / np.where(ok, weight, 1.0)[:, None],
                     plain / np.maximum(mean, 1)[:, None])
        toward = view.eye[None, :] - c if view.perspective else view.direction[None, :]
        back = np.einsum("ij,ij->i", n, toward) < 0.0
        centroids[multi] = c[multi]
        normals[multi] = (n * np.where(back, -1.0, 1.0)[:, None])[multi]
    return (np.ascontiguousarray(centroids), np.ascontiguousarray(normals), face,
            of_face.astype(np.int64))


def _new_frame(settings: RenderSettings, sampling: Sampling, tables: ChannelTables,
               colours: PointColours, spectrum: bool, layers: int = 0,
               textured: bool = False, reuse: _Reuse | None = None,
               texture_bound: tuple[Texturing, float] | None = None) -> Frame:
    """Output arrays for the shading pass: new, or the caller's (``reuse``). The shaded
    channels are XYZ (spectral, exact) or linear sRGB (RGB mode, and camera RGB with a
    sensor); ``converted`` is the other of the two. A textured frame is clamped unless
    ``texture_bound``, its Texturing and largest texel (:func:`texel_max`), lets
    :func:`~engine.kernels.shading.frame_bound` prove it bounded."""
    height, width = settings.height, settings.width
    n_spectrum = sampling.n if spectrum else 0
    if reuse is not None:
        rgb_shaded = settings.mode == "rgb" or settings.sensor is not None
        shaded, converted = (reuse.rgb, reuse.xyz) if rgb_shaded else (reuse.xyz, reuse.rgb)
        if converted is None:
            converted = np.empty((height, width, 3), dtype=np.float32)
        spec = reuse.spectrum if n_spectrum else np.empty((1, 1, 0), dtype=np.float32)
        return _frame(settings, sampling, tables, colours, layers, n_spectrum, shaded, converted,
                      spec, reuse.object_id, textured, texture_bound)
    return _frame(settings, sampling, tables, colours, layers, n_spectrum,
                  np.empty((height, width, 3), dtype=np.float32),
                  np.empty((height, width, 3), dtype=np.float32),
                  np.empty((height, width, n_spectrum) if n_spectrum else (1, 1, 0), dtype=np.float32),
                  np.empty((height, width), dtype=np.int32), textured, texture_bound)


def _frame(settings: RenderSettings, sampling: Sampling, tables: ChannelTables,
           colours: PointColours, layers: int, n_spectrum: int, shaded: np.ndarray,
           converted: np.ndarray, spectrum: np.ndarray, object_id: np.ndarray,
           textured: bool, texture_bound: tuple[Texturing, float] | None) -> Frame:
    """The :class:`~engine.kernels.shading.Frame` over the given output arrays."""
    height = settings.height
    to_other = XYZ_TO_SRGB_MATRIX if sampling.is_spectral else sampling.xyz_weights.T
    if settings.sensor is not None:  # camera RGB: no matrix to anything; rgb is the shaded channels
        to_other = np.eye(3)
    if texture_bound is not None:
        bounded = frame_bound(tables, colours, to_other, layers, *texture_bound)
    else:  # a textured frame without its textures' bound is clamped
        bounded = not textured and frame_bound(tables, colours, to_other, layers)
    return Frame(shaded=shaded, converted=converted, spectrum=spectrum, object_id=object_id,
                 n_spectrum=n_spectrum,
                 conversion=np.ascontiguousarray(to_other),
                 clamp=not bounded,
                 row_order=interleaved_bands(height, SHADE_BAND))


def _colour_stage(scene: Scene, settings: RenderSettings,
                  frame: Frame) -> tuple[np.ndarray | None, np.ndarray, np.ndarray | None]:
    """XYZ and linear sRGB (H, W, 3) float32, with the luminance-only output or white balance
    applied to the sRGB when asked for, and the adopted white of the white balance (or None)."""
    xyz, rgb = ((frame.converted, frame.shaded) if settings.mode == "rgb"
                else (frame.shaded, frame.converted))
    if settings.sensor is not None:
        return None, frame.shaded, None
    if settings.mode == "rgb" and (settings.rgb_space != DEFAULT_RGB_SPACE
                                   or settings.rgb_prefilter != "none"):
        # the shaded channels are the strategy's own RGB: result.rgb is linear sRGB as always
        rgb = np.clip(xyz_to_linear_srgb(xyz), -FLOAT32_MAX, FLOAT32_MAX).astype(np.float32)
    white = None
    if settings.white_balance and not settings.achromatic:
        white = _adopted_white(scene, settings)
    if settings.achromatic or settings.white_balance:
        rgb = _display_rgb(scene, settings, xyz, white)
    return xyz, rgb, white


def _camera_space(camera: CameraFrame, positions: np.ndarray) -> np.ndarray:
    """``camera.to_camera(positions)`` of (V, 3) points, bitwise, by a kernel (by numpy below
    :data:`~engine.kernels.NUMPY_BELOW` points)."""
    if not positions.size:
        return np.zeros((0, 3))
    if positions.shape[0] < NUMPY_BELOW:
        return camera.to_camera(positions)
    return camera_coordinates(np.ascontiguousarray(positions, dtype=np.float64), camera.eye,
                              camera.right, camera.up, camera.forward)


def hidden_face_count(scene: Scene) -> int:
    """How many faces a render of ``scene`` (with its own settings) skips as hidden back
    faces (:func:`hidden_back_faces`)."""
    settings = effective_settings(scene)
    geometry, camera, _ = _vertex_stage(scene, settings, tuple(scene.materials))
    hidden = hidden_back_faces(scene, _camera_space(camera, geometry.positions),
                               geometry.face_back, camera.near)
    return 0 if hidden is None else int(hidden.sum())


def hidden_back_faces(scene: Scene, cam_coords: np.ndarray, face_back: np.ndarray,
                      near: float) -> np.ndarray | None:
    """``(F,)`` bool: faces no pixel can show, which the rasterizer may skip; None if none.

    The back faces of a closed object (:attr:`engine.meshes.Mesh.closed`) that lies wholly at
    depth ≥ ``near``: the camera is then outside it (it is at depth 0 < near) and the near
    plane does not cut it open, so every ray meets one of its front faces before any of its
    back faces. The image is the same as with every face drawn (a test renders both)."""
    hidden = None
    v0 = f0 = 0
    for obj in scene.objects:
        nv, nf = obj.mesh.vertices.shape[0], obj.mesh.faces.shape[0]
        if obj.mesh.closed and nv and cam_coords[v0:v0 + nv, 2].min() >= near:
            if hidden is None:
                hidden = np.zeros(face_back.shape[0], dtype=np.bool_)
            hidden[f0:f0 + nf] = face_back[f0:f0 + nf]
        v0 += nv
        f0 += nf
    return hidden


def _display_rgb(scene: Scene, settings: RenderSettings, xyz: np.ndarray,
                 white: np.ndarray | None = None) -> np.ndarray:
    """Linear sRGB with the optional luminance-only output or white balance applied."""
    if settings.achromatic:
        return luminance_rgb(xyz).astype(np.float32)
    if white is None:
        white = _adopted_white(scene, settings)
    adapted = white_balance(xyz.astype(np.float64), white, transform=settings.white_balance)
    rgb = xyz_to_linear_srgb(adapted)
    return np.clip(rgb, -FLOAT32_MAX, FLOAT32_MAX).astype(np.float32)


def _adopted_white(scene: Scene, settings: RenderSettings) -> np.ndarray:
    """XYZ (3,) of the white to adapt from: ``[render] white``, else the first light, else the
    ambient light; its chromaticity only (the scale is arbitrary). SceneError if it has no
    luminance."""
    ref = settings.white or (scene.lights[0].spectrum if scene.lights else None)
    key = "render.white" if settings.white else "light[0].spectrum"
    if ref is None:
        ref, key = scene.ambient.spectrum, "ambient.spectrum"
    values = ref.on(settings.wavelengths)
    peak = float(values.max())
    # only the white's chromaticity matters: scale by the peak so that huge values cannot overflow
    xyz = spectrum_xyz(values / peak if peak > 0 else values, settings.observer, settings.wavelengths)
    if not (np.all(np.isfinite(xyz)) and xyz[1] > 0):
        raise SceneError(f"{scene.name}: {key}: the adopted white of white_balance, spectrum "
                         f"{ref.label!r}, has XYZ {list(xyz)}; expected a finite white with "
                         "luminance Y > 0 (set render.white)")
    return xyz


def shadow_plan(scene: Scene, settings: RenderSettings | None = None) -> list[tuple[bool, str]]:
    """Per scene light: whether a render traces its shadow rays, and why (not).

    No shadow work for a light with ``shadows = false``, nor where no surface can shadow
    another: a scene without objects, one whose faces all lie in one plane (a ray leaving the
    plane never meets it again), or a single opaque closed convex object seen from outside
    (:attr:`engine.meshes.Mesh.convex`; it can only shadow itself where N·L ≤ 0, already
    unlit). The latter tests run only when a light asks for shadows."""
    reason = None
    if any(light.shadows for light in scene.lights):
        reason = _no_occlusion(scene, settings or effective_settings(scene))
    plan = []
    for light in scene.lights:
        if not light.shadows:
            plan.append((False, "shadows = false"))
        elif reason:
            plan.append((False, reason))
        else:
            plan.append((True, "ray-cast shadows"))
    return plan


def _no_occlusion(scene: Scene, settings: RenderSettings) -> str | None:
    """Why no surface of ``scene`` can shadow another, or None."""
    if not scene.objects:
        return "no surfaces"
    if len(scene.objects) == 1:
        obj = scene.objects[0]
        if obj.mesh.convex and not scene.materials[obj.material].transmits:
            camera = camera_frame(scene.camera, settings.width, settings.height)
            if _camera_space(camera, obj.mesh.vertices)[:, 2].min() >= camera.near:
                return "nothing to shadow: a single convex solid seen from outside"
    if _in_one_plane([o.mesh for o in scene.objects]):
        return "nothing to shadow: every surface lies in one plane"
    return None


def _in_one_plane(meshes: list) -> bool:
    """Whether every face of ``meshes`` lies in one plane: every non-zero face normal parallel
    to the first one, N (|Nᵢ·N| ≥ 1 − 1e-12), and every vertex within 1e-12 × the size of the
    meshes' bounding box of the plane through the first vertex with normal N; False when no
    face has a normal. The first faces and vertices of each mesh are tested first, since most
    scenes fail there, before a pass over all of them (20 ms for 328k faces)."""
    n = None
    for mesh in meshes:
        flat = mesh.face_normals.reshape(-1)
        first = int(np.argmax(flat != 0.0))
        if flat.shape[0] and flat[first] != 0.0:
            n = mesh.face_normals[first // 3]
            break
    if n is None:
        return False
    meshes = [mesh for mesh in meshes if mesh.vertices.shape[0]]
    low = np.min([mesh.bounds[0] for mesh in meshes], axis=0)
    high = np.max([mesh.bounds[1] for mesh in meshes], axis=0)
    tolerance = 1e-12 * max(float(np.linalg.norm(high - low)), 1e-300)
    origin = meshes[0].vertices[0]
    for head in (64, None):
        for mesh in meshes:
            normals = mesh.face_normals[:head]
            parallel = np.abs(normals @ n) >= 1.0 - 1e-12
            if not parallel.all() and np.any(normals[~parallel] != 0.0):
                return False
            if not np.all(np.abs((mesh.vertices[:head] - origin) @ n) <= tolerance):
                return False
    return True


def light_bundle(scene: Scene, entries: LightEntries | None = None,
                 plan: list[tuple[bool, str]] | None = None) -> Lights:
    """The kernels' lights (:class:`~engine.kernels.lighting.Lights`): one per light entry
    (:func:`engine.lights.light_entries`; area lights are K lobed point lights), with the
    shadow flags of ``plan`` (:func:`shadow_plan`)."""
    entries = light_entries(scene) if entries is None else entries
    plan = shadow_plan(scene) if plan is None else plan
    n = len(entries)
    kind = np.zeros(n, dtype=np.int8)
    position = np.zeros((n, 3))
    direction = np.zeros((n, 3))
    att = np.zeros((n, 3))
    constant = np.ones(n, dtype=np.bool_)
    axis = np.zeros((n, 3))
    cone = np.zeros(n)
    falloff = np.zeros(n)
    lobe = np.zeros(n, dtype=np.bool_)
    shadows = np.zeros(n, dtype=np.bool_)
    for e in range(n):
        i = int(entries.source[e])
        light = scene.lights[i]
        shadows[e] = plan[i][0]
        if light.type == "directional":
            kind[e] = DIRECTIONAL
            direction[e] = -np.asarray(light.direction)  # L points from the surface to the light
            continue
        kind[e] = SPOT if light.type == "spot" else POINT
        position[e] = entries.position[e]
        att[e] = light.attenuation
        constant[e] = constant_attenuation(light.attenuation) is not None
        axis[e] = entries.axis[e]
        if light.type == "spot":
            cone[e], falloff[e] = light.cone, light.falloff
        lobe[e] = light.type == "area"
    return Lights(kind, position, direction, att, constant, axis, cone, falloff, lobe, shadows,
                  directed_lights(kind, lobe))


def material_bundle(scene: Scene, names: tuple[str, ...]) -> Materials:
    """The materials ``names`` (in the tables' row order) for the kernels
    (:class:`~engine.kernels.lighting.Materials`)."""
    mats = [scene.materials[n] for n in names]
    shininess = np.array([m.shininess for m in mats], dtype=np.float64)
    blinn = np.array([m.specular == "blinn" for m in mats], dtype=np.bool_)
    has_specular = np.array([bool(np.any(m.ks.on(scene.render.wavelengths) > 0)) for m in mats],
                            dtype=np.bool_)
    return Materials(shininess, blinn, has_specular)
