"""``spectrashade info``: what a scene uses and what a render of it needs."""

from __future__ import annotations

import numpy as np

from spectra import Spectrum, SpectrumError, normalise_light

from ..compile_ahead import cold_compile_estimate
from ..kernels import KERNELS
from ..lights import light_area
from ..rendering import (MAX_LAYERS, effective_settings, estimate_bytes, extended_spectra,
                         hidden_face_count, render_sampling, shadow_plan)
from ..scene import Scene, check_scene, scene_notes
from ..tables import constant_attenuation, scene_transmits

# "linear" is either a table of fewer than 6 points or colour-science's own choice (its
# illuminants and light sources carry LinearInterpolator), so the text names no reason.
_INTERPOLATIONS = {"linear": "linear interpolation",
                   "sprague": "Sprague interpolation", "cubic spline": "cubic spline interpolation"}


def _adapts(space: str) -> bool:
    from spectra.colourspaces import adapts

    return adapts(space)


def describe_spectrum(spectrum: Spectrum) -> str:
    """A spectrum's label, with how it was brought onto the 1 nm grid when it was
    interpolated (:attr:`spectra.Spectrum.interpolation`), e.g. ``"table (linear
    interpolation)"``."""
    how = _INTERPOLATIONS.get(spectrum.interpolation, spectrum.interpolation)
    return spectrum.label if spectrum.interpolation == "none" else f"{spectrum.label} ({how})"


def scene_features(scene: Scene) -> dict[str, object]:
    """The lighting terms, light kinds and shading models ``scene`` uses.

    Keys: ``ambient`` (bool), ``diffuse`` (bool), ``specular`` (set of "phong"/"blinn" used by
    materials with a non-zero ks), ``attenuation`` (bool: some point light's attenuation
    depends on distance), ``lights`` (dict kind → count), ``shading`` (set of models).
    """
    used = {o.material for o in scene.objects}
    mats = [m for name, m in scene.materials.items() if name in used]
    wl = scene.render.wavelengths
    lights: dict[str, int] = {}
    for light in scene.lights:
        lights[light.type] = lights.get(light.type, 0) + 1
    return {
        "ambient": scene.ambient.intensity > 0 and any(np.any(m.ka.on(wl) > 0) for m in mats),
        "diffuse": bool(scene.lights) and any(np.any(m.kd.on(wl) > 0) for m in mats),
        "specular": {scene.render.specular or m.specular for m in mats
                     if np.any(m.ks.on(wl) > 0)} if scene.lights else set(),
        "attenuation": any(l.type != "directional" and constant_attenuation(l.attenuation) is None
                           for l in scene.lights),
        "lights": lights,
        "shading": {scene.render.shading or o.shading for o in scene.objects},
    }


def scene_info(scene: Scene) -> str:
    """A human-readable summary: settings, lights, materials, objects, needs, memory."""
    check_scene(scene)
    s = effective_settings(scene)
    sampling = render_sampling(s, scene)
    lines = [f"scene {scene.name}",
             f"  image     {s.width}×{s.height}, mode {s.mode}"
             + (f", N={s.samples} {s.placement}" if s.mode == "spectral" else "")
             + (f" (1 nm, N = {sampling.n})" if s.mode == "exact" else "")
             + f", display {scene.output.display}, exposure {scene.output.exposure:g}"
             + (f", colourspace {scene.output.colourspace}"
                + (f" ({scene.output.cat} from D65)" if _adapts(scene.output.colourspace) else "")
                if scene.output.colourspace != "sRGB" else "")
             + (f", interpolation {s.interpolation}" if s.interpolation != "perspective" else "")
             + (f", gouraud {s.gouraud}" if s.gouraud != "barycentric" else ""),
             f"  camera    {scene.camera.projection}, eye {list(scene.camera.eye)}, "
             f"target {list(scene.camera.target)}"
             + (f", fov {scene.camera.fov:g}°" if scene.camera.projection == "perspective"
                else f", height {scene.camera.height:g}")]
    if not s.wavelengths.is_default:
        lines.append(f"  wavelengths {s.wavelengths} at 1 nm ({s.wavelengths.size} values; the "
                     "default is 400–700 nm)")
    for where, how in extended_spectra(scene):
        lines.append(f"  extended  {where}: {how} (as colour-science extrapolates)")
    if s.sensor is not None:
        ext = f"; extended over {s.sensor.extended} with its end values" if s.sensor.extended else ""
        lines.append(f"  sensor    {s.sensor.name}: camera RGB instead of XYZ ({s.sensor.interpolation} "
                     f"onto the grid{ext}); {s.sensor.normalisation}")
    lines.append(f"  ambient   {describe_spectrum(scene.ambient.spectrum)}, "
                 f"intensity {scene.ambient.intensity:g}")
    plan = shadow_plan(scene, s)
    for light in scene.lights:
        where = (f"at {list(light.position)}, attenuation {list(light.attenuation)}"
                 if light.type != "directional" else f"direction {[round(v, 4) for v in light.direction]}")
        if light.type == "spot":
            where += (f", pointing {[round(v, 4) for v in light.direction]}, cone {light.cone:g}°, "
                      f"falloff {light.falloff:g}°")
        elif light.type == "area":
            extent = (f"{light.size[0]:g} × {light.size[1]:g}" if light.shape == "rect"
                      else f"radius {light.radius:g}")
            where += (f", normal {[round(v, 4) for v in light.direction]}, {light.shape} {extent} "
                      f"(area {light_area(light):.4g}), {light.samples} point-light samples")
        try:
            normalise_light(light.spectrum, max(light.intensity, 1.0), sampling)
            seen = ""
        except SpectrumError:
            seen = "  ← NOT SEEN by this sampling (zero luminance)"
        lines.append(f"  light     {light.name}: {light.type} {describe_spectrum(light.spectrum)}, "
                     f"intensity {light.intensity:g}, {where}{seen}")
    for name, m in scene.materials.items():
        lines.append(f"  material  {name}: kd {describe_spectrum(m.kd)}, ks {describe_spectrum(m.ks)}, "
                     f"ka {describe_spectrum(m.ka)}, "
                     + (f"kt {describe_spectrum(m.kt)}, " if m.transmits else "")
                     + f"shininess {m.shininess:g}, {scene.render.specular or m.specular}")
    faces = 0
    for o in scene.objects:
        nf = o.mesh.faces.shape[0]
        faces += nf
        polygons = nf if o.mesh.polygons is None else int(o.mesh.polygons.max()) + 1
        uvs = ", UVs" if o.mesh.uvs is not None else ""
        lines.append(f"  object    {o.name}: {polygons} polygons, {nf} triangles, "
                     f"{o.mesh.vertices.shape[0]} vertices{uvs}, "
                     f"{scene.render.shading or o.shading} shading, material {o.material}")
    if not scene.objects:
        lines.append("  object    none (the image is the background)")
    pixels = s.width * s.height
    casting = [(light, why) for light, (casts, why) in zip(scene.lights, plan) if casts]
    if scene.lights:
        parts = []
        for light, (casts, why) in zip(scene.lights, plan):
            k = light.samples if light.type == "area" else 1
            parts.append(f"{light.name}: " + (f"ray-cast, {k} shadow ray{'s' if k > 1 else ''} per lit "
                                              "pixel" if casts else f"none ({why})"))
        lines.append("  shadows   " + "; ".join(parts))
        if casting:
            rays = sum(l.samples if l.type == "area" else 1 for l, _ in casting)
            faces_all = sum(o.mesh.faces.shape[0] for o in scene.objects)
            lines.append(f"  rays      up to {rays} × {pixels} = {rays * pixels:,} shadow rays a "
                         f"frame (one per light sample and lit pixel, flat centroid or Gouraud "
                         f"vertex), against a BVH over {faces_all} triangles built once for these "
                         "meshes; about 0.06–0.2 µs a ray on 2 cores (benchmarks/shadows.py)")
    if scene_transmits(scene):
        lines.append(f"  transmits {', '.join(n for n, m in scene.materials.items() if m.transmits)}: "
                     f"shaded in {sampling.n} samples per pixel (products of spectra are integrated "
                     "per pixel, not contracted ahead), up to 4 transmitting layers per pixel "
                     "(docs/design.md, \"Transmission\")")
    f = scene_features(scene)
    terms = [t for t in ("ambient", "diffuse") if f[t]]
    terms += [f"{m} specular" for m in sorted(f["specular"])]
    if f["attenuation"]:
        terms.append("distance attenuation")
    lines.append("  needs     " + (", ".join(terms) or "nothing but the background")
                 + "; lights " + (", ".join(f"{n} {k}" for k, n in f["lights"].items()) or "none")
                 + "; shading " + (", ".join(sorted(f["shading"])) or "none"))
    skipped = []
    if not f["specular"]:
        skipped.append("specular (every ks is 0)")
    if not f["attenuation"]:
        skipped.append("distance attenuation (constant, folded into the tables)")
    if not f["ambient"]:
        skipped.append("ambient")
    if scene.lights and not casting:
        skipped.append("shadow rays (" + plan[0][1] + ")" if len({w for _, w in plan}) == 1
                       else "shadow rays (no light casts shadows)")
    missing = {"flat": "per-face pass", "gouraud": "per-vertex pass"}
    skipped += [f"{v} ({k} unused)" for k, v in missing.items() if k not in f["shading"]]
    hidden = hidden_face_count(scene)
    if hidden:
        skipped.append(f"{hidden} hidden back faces (closed objects seen from outside)")
    lines.append("  skips     " + (", ".join(skipped) or "nothing"))
    lines += [f"  note      {note}" for note in scene_notes(scene)]
    per_pixel = "3 channels (XYZ)" if s.mode != "rgb" else "3 channels (linear sRGB)"
    if scene_transmits(scene) and s.mode != "rgb":
        lines.append(f"  outputs   PNG / RGB or XYZ EXR and spectral EXR: {sampling.n} + 3 channels per "
                     "pixel (transmitting materials: the N samples are shaded and integrated per pixel)")
    else:
        lines.append(f"  outputs   PNG / RGB or XYZ EXR: {per_pixel} per pixel, N = {sampling.n} only in "
                     f"the per-frame tables; spectral EXR: {sampling.n} + 3 channels per pixel")
    lines.append(f"  kernels   {len(KERNELS)} numba kernels, one compiled specialisation each, "
                 f"cached next to the package (a cold cache compiles them in {cold_compile_estimate(scene)})")
    channels = sampling.n + 3 if scene_transmits(scene) and s.mode != "rgb" else 3
    layers = MAX_LAYERS if scene_transmits(scene) else 0
    vertices = sum(o.mesh.vertices.shape[0] for o in scene.objects)
    mem = estimate_bytes(s.width, s.height, channels, faces, vertices, layers)
    mem_spec = estimate_bytes(s.width, s.height, sampling.n + 3, faces, vertices, layers)
    lines.append(f"  memory    about {mem / 2**20:.0f} MiB (XYZ/PNG/RGB/XYZ EXR), "
                 f"{mem_spec / 2**20:.0f} MiB with the spectral EXR output")
    return "\n".join(lines)


def asset_info(path: str) -> str:
    """What a mesh file holds (:func:`engine.assets.load_asset`): its parts with their
    polygons, triangles, UVs and materials, the materials' values as the scene reads them,
    and its glTF cameras and lights."""
    from ..assets import load_asset
    from ..meshes import POLYGONS, UVS

    asset = load_asset(path, where=path)
    lines = [f"mesh file {path}: {len(asset.parts)} part{'s' * (len(asset.parts) != 1)}"]
    for part in asset.parts:
        tm = part.mesh
        polygons = tm.face_attributes.get(POLYGONS)
        count = len(tm.faces) if polygons is None else int(np.unique(polygons).size)
        lines.append(f"  part      {count} polygons, {len(tm.faces)} triangles, "
                     f"{len(tm.vertices)} vertices, {'UVs' if UVS in tm.vertex_attributes else 'no UVs'}"
                     f", material {part.material or '(none: the default grey)'}")
    for name, table in asset.materials.items():
        values = ", ".join(f"{k} {_table_value(v)}" for k, v in table.items())
        lines.append(f"  material  {name}: {values}")
    for camera in asset.cameras:
        lens = (f"fov {camera['fov']:.4g}°" if camera["projection"] == "perspective"
                else f"height {camera['height']:.4g}")
        lines.append(f"  camera    {camera['projection']}, eye "
                     f"{np.round(camera['eye'], 4).tolist()}, {lens}")
    for light in asset.lights:
        lines.append(f"  light     {light['name']}: {light['type']}, intensity "
                     f"{light['intensity']:g}, spectrum {_table_value(light['spectrum'])}")
    return "\n".join(lines)


def _table_value(value) -> str:
    if isinstance(value, dict) and "rgb" in value:
        return "rgb " + "/".join(f"{c:.4g}" for c in value["rgb"])
    if isinstance(value, dict) and "texture" in value:
        image = f" image {value['image']}" if "image" in value else ""
        return (f"texture {value['texture']}{image}"
                + (f" × {value['tint']}" if "tint" in value else ""))
    return f"{value:.4g}" if isinstance(value, float) else str(value)
