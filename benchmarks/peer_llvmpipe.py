"""Peer benchmark: the render_speed.py scene drawn by OpenGL on Mesa's llvmpipe (CPU), headless.

    python benchmarks/peer_llvmpipe.py [--repeats 5] [--width 1920 --height 1080]
                                       [--subdivisions 5,7] [--check]

The scenes of ``benchmarks/render_speed.py`` (``--scenes``, default its ``benchmark_scene``; the
meshes are the engine's own, vertex for vertex). The benchmark scene: a trimesh icosphere
(subdivisions 5 = 20480 and 7 = 327680 triangles, angle-weighted vertex normals, as the engine
makes them) on a 2-triangle plane of size 10 at y = -1; camera eye (0, 1.2, 4.5), target
(0, 0.2, 0), 40° vertical field of view; two point lights (the first attenuated by
[1, 0, 0.01]), per-pixel Blinn-Phong with ambient, two-sided lighting. The light and material
values are the engine's own (``spectra``: the same light normalisation and sampling), so only
the renderer differs. Drawn with moderngl through EGL on llvmpipe, which is a
multi-threaded, LLVM-JIT-compiled software rasterizer, into a 1920×1080 RGBA32F
framebuffer with a 24-bit depth buffer. Two cases:

``rgb``       a fragment shader evaluating the equation on 3 channels (the lights' and
              materials' linear sRGB values of the engine's RGB mode);
``spectral``  a fragment shader evaluating it at 31 samples (material ka/kd/ks, ambient and
              lights as ``uniform float[31]`` arrays: the engine's box sampling, N = 31) and
              integrating to XYZ with a ``uniform vec3[31]`` weight array; it writes XYZ only
              (no spectral buffer).

A frame is clear + draw (sphere, then plane) + ``ctx.finish()``; "with read-back" adds
reading the float framebuffer into a numpy array (H, W, 4) float32, as the engine's
``render()`` returns arrays in memory, so that is the number to compare with render_speed.py.
Both are the median of ``--repeats`` frames after two warm-up frames (the first one has
llvmpipe JIT-compile the shaders).

``--check`` also renders the scene with our engine (at 480×270) and prints how far the
peer's image is from ours, to show that both draw the same picture.

The peer is optional and not a project dependency. Install it with::

    apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 && pip install moderngl

Without it, the script says so, prints that line and exits with status 0.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "benchmarks"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

INSTALL_HINT = "apt-get install -y libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 && pip install moderngl"
CASES = ("rgb", "spectral")
CASE_LABELS = {"rgb": "rgb", "spectral": "spectral N=31, XYZ"}
SAMPLES = 31
NEAR, FAR = 0.01, 100.0
WARMUP_FRAMES = 2

_removed_lp_num_threads: str | None = None


# ----------------------------------------------------------------------------- context

def _configure_environment() -> None:
    """Ask Mesa for llvmpipe with its default thread count; must run before the first context."""
    global _removed_lp_num_threads
    os.environ["LIBGL_ALWAYS_SOFTWARE"] = "1"
    os.environ["GALLIUM_DRIVER"] = "llvmpipe"
    # With libglvnd, a machine with a GPU vendor's EGL could pick that first: ask for Mesa's.
    mesa_vendor = "/usr/share/glvnd/egl_vendor.d/50_mesa.json"
    if os.path.exists(mesa_vendor):
        os.environ.setdefault("__EGL_VENDOR_LIBRARY_FILENAMES", mesa_vendor)
    removed = os.environ.pop("LP_NUM_THREADS", None)
    if removed is not None:
        _removed_lp_num_threads = removed


def _create_context():
    _configure_environment()
    import moderngl

    try:
        return moderngl.create_standalone_context(backend="egl")
    except TypeError:  # older moderngl spells it differently
        return moderngl.create_context(standalone=True, backend="egl")


def llvmpipe_threads() -> int | None:
    """Number of llvmpipe rasterizer threads in this process (Linux: /proc/self/task), or None."""
    task = Path("/proc/self/task")
    if not task.is_dir():
        return None
    count = 0
    for t in task.iterdir():
        try:
            if (t / "comm").read_text().strip().startswith("llvmpipe-"):
                count += 1
        except OSError:
            continue
    return count


def available() -> tuple[bool, str]:
    """Whether the peer can run here: (True, GL_RENDERER) or (False, why not)."""
    try:
        import moderngl  # noqa: F401
    except ImportError as exc:
        return False, f"moderngl is not installed ({exc})"
    try:
        import trimesh  # noqa: F401
    except ImportError as exc:
        return False, f"trimesh is not installed ({exc})"
    try:
        ctx = _create_context()
    except Exception as exc:  # glcontext raises plain Exceptions when libEGL or a driver is missing
        return False, f"no headless EGL OpenGL context ({type(exc).__name__}: {exc})"
    try:
        renderer = str(ctx.info.get("GL_RENDERER", ""))
        version = ctx.version_code
    finally:
        ctx.release()
    if "llvmpipe" not in renderer.lower():
        return False, f"the EGL context is not llvmpipe but {renderer!r}"
    if version < 330:
        return False, f"{renderer} offers OpenGL {version}, need 3.3 core"
    return True, renderer


# ----------------------------------------------------------------------------- scene

@dataclass
class Mesh:
    vertices: np.ndarray   # (V, 6) float32: position, normal
    faces: np.ndarray      # (F, 3) uint32
    material: str


@dataclass
class Material:
    ka: np.ndarray   # (C,) float32 samples (C = 3 or N)
    kd: np.ndarray
    ks: np.ndarray
    shininess: float
    has_spec: bool


@dataclass
class SceneData:
    """Everything the shaders need for one case, taken from render_speed's scene."""

    meshes: list[Mesh]
    materials: dict[str, Material]
    ambient: np.ndarray          # (C,) float32
    light_pos: np.ndarray        # (L, 3) float32
    light_att: np.ndarray        # (L, 3) float32
    light_values: np.ndarray     # (L, C) float32
    background: np.ndarray       # (3,) clear colour (RGB or XYZ)
    xyz_weights: np.ndarray      # (N, 3) float32 (spectral case)
    eye: np.ndarray
    mvp: np.ndarray              # (4, 4) float64, row-major maths (clip = mvp @ [p, 1])
    triangles: int = 0
    notes: list[str] = field(default_factory=list)


def look_at(eye, target, up) -> np.ndarray:
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2)
    m = np.zeros((4, 4))
    m[0, 0], m[1, 1] = f / aspect, f
    m[2, 2], m[2, 3] = (far + near) / (near - far), 2 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def engine_mesh(obj) -> Mesh:
    """An engine :class:`~engine.scene.SceneObject`'s world-space mesh as the peer draws it:
    the same positions, vertex normals (angle-weighted, as trimesh's) and winding."""
    m = obj.mesh
    v = np.hstack([m.vertices, m.vertex_normals]).astype(np.float32)
    return Mesh(np.ascontiguousarray(v), np.ascontiguousarray(m.faces, dtype=np.uint32), obj.material)


def scene_data(case: str, subdivisions: int, width: int, height: int,
               scene_name: str = "benchmark") -> SceneData:
    """A render_speed scene (``render_speed.SCENES[scene_name]``), sampled for ``case``
    ("rgb": 3 channels; "spectral": N = 31)."""
    from render_speed import SCENES
    from engine import scene_from_dict
    from engine.tables import background_radiance
    from spectra import make_sampling, normalise_light, rgb_sampling

    raw = SCENES[scene_name](subdivisions, width, height)
    scene = scene_from_dict(raw)
    sampling = rgb_sampling() if case == "rgb" else make_sampling(SAMPLES, "box")
    f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731

    materials = {}
    for name, m in scene.materials.items():
        ks = sampling.sample_reflectance(m.ks.values)
        materials[name] = Material(f32(sampling.sample_reflectance(m.ka.values)),
                                   f32(sampling.sample_reflectance(m.kd.values)), f32(ks),
                                   float(m.shininess), bool(np.any(ks > 0)))
        if m.specular != "blinn" and np.any(ks > 0):
            raise ValueError(f"material {name}: the peer shader implements Blinn only")
    ambient = normalise_light(scene.ambient.spectrum, scene.ambient.intensity, sampling) \
        if scene.ambient.intensity > 0 else np.zeros(sampling.n)
    if any(light.type != "point" for light in scene.lights):
        raise ValueError("the peer shader implements point lights only")
    light_values = np.array([normalise_light(light.spectrum, light.intensity, sampling)
                             for light in scene.lights])
    bg = background_radiance(scene, sampling)
    if case == "spectral":
        bg = bg @ sampling.xyz_weights

    meshes = [engine_mesh(obj) for obj in scene.objects]
    cam = scene.camera
    mvp = perspective(cam.fov, width / height, NEAR, FAR) @ look_at(cam.eye, cam.target, cam.up)
    return SceneData(meshes=meshes, materials=materials, ambient=f32(ambient),
                     light_pos=f32([light.position for light in scene.lights]),
                     light_att=f32([light.attenuation for light in scene.lights]),
                     light_values=f32(light_values), background=np.asarray(bg, dtype=np.float64),
                     xyz_weights=f32(sampling.xyz_weights), eye=np.asarray(cam.eye, dtype=np.float64),
                     mvp=mvp, triangles=sum(int(m.faces.shape[0]) for m in meshes))


# ----------------------------------------------------------------------------- shaders

VERTEX_SHADER = """
#version 330
uniform mat4 mvp;            // world -> clip (the objects are in world space)
in vec3 in_pos;
in vec3 in_normal;
out vec3 v_pos;
out vec3 v_normal;
void main() {
    v_pos = in_pos;
    v_normal = in_normal;
    gl_Position = mvp * vec4(in_pos, 1.0);
}
"""

# Geometric factors per light, shared by all channels, as engine/shading.py:
#   g_L = f_L max(N.L, 0),  h_L = f_L max(N.H, 0)^n (Blinn; 0 where N.L <= 0),
#   f_L = min(1 / (c1 + c2 d + c3 d^2), 1); two-sided: normals flipped on back faces.
FRAGMENT_COMMON = """
#version 330
#define NUM_LIGHTS {lights}
uniform vec3 eye;
uniform vec3 light_pos[NUM_LIGHTS];
uniform vec3 light_att[NUM_LIGHTS];
uniform float shininess;
uniform bool has_spec;
in vec3 v_pos;
in vec3 v_normal;
out vec4 frag;

void geometry(out float g[NUM_LIGHTS], out float h[NUM_LIGHTS]) {{
    vec3 n = normalize(v_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 v = normalize(eye - v_pos);
    for (int i = 0; i < NUM_LIGHTS; ++i) {{
        g[i] = 0.0;
        h[i] = 0.0;
        vec3 l = light_pos[i] - v_pos;
        float d = length(l);
        if (d <= 1e-12) continue;
        l /= d;
        float denom = light_att[i].x + light_att[i].y * d + light_att[i].z * d * d;
        float f = denom <= 1.0 ? 1.0 : 1.0 / denom;
        float ndotl = dot(n, l);
        if (ndotl <= 0.0) continue;
        g[i] = f * ndotl;
        if (has_spec) {{
            vec3 hv = l + v;
            float hn = length(hv);
            float x = hn > 1e-12 ? clamp(dot(n, hv) / hn, 0.0, 1.0) : 0.0;
            h[i] = shininess == 0.0 ? f : (x > 0.0 ? f * pow(x, shininess) : 0.0);
        }}
    }}
}}
"""

FRAGMENT_RGB = """
uniform vec3 ka;
uniform vec3 kd;
uniform vec3 ks;
uniform vec3 ambient;
uniform vec3 light_rgb[NUM_LIGHTS];
void main() {
    float g[NUM_LIGHTS];
    float h[NUM_LIGHTS];
    geometry(g, h);
    vec3 c = ka * ambient;
    for (int i = 0; i < NUM_LIGHTS; ++i)
        c += (g[i] * kd + h[i] * ks) * light_rgb[i];
    frag = vec4(c, 1.0);
}
"""

FRAGMENT_SPECTRAL = """
#define N {n}
uniform float ka[N];
uniform float kd[N];
uniform float ks[N];
uniform float ambient[N];
uniform float light_spd[NUM_LIGHTS * N];   // light i, sample k at [i * N + k]
uniform vec3 xyz_weights[N];               // CMFs integrated over each bin
void main() {{
    float g[NUM_LIGHTS];
    float h[NUM_LIGHTS];
    geometry(g, h);
    vec3 xyz = vec3(0.0);
    for (int k = 0; k < N; ++k) {{
        float radiance = ka[k] * ambient[k];
        for (int i = 0; i < NUM_LIGHTS; ++i)
            radiance += (g[i] * kd[k] + h[i] * ks[k]) * light_spd[i * N + k];
        xyz += radiance * xyz_weights[k];
    }}
    frag = vec4(xyz, 1.0);
}}
"""


def fragment_shader(case: str, lights: int) -> str:
    body = FRAGMENT_RGB if case == "rgb" else FRAGMENT_SPECTRAL.format(n=SAMPLES)
    return FRAGMENT_COMMON.format(lights=lights) + body


# ----------------------------------------------------------------------------- drawing

class PeerRenderer:
    """One case of the scene, ready to draw into an RGBA32F framebuffer with depth."""

    def __init__(self, ctx, case: str, data: SceneData, width: int, height: int):
        import moderngl

        self.ctx, self.case, self.data, self.width, self.height = ctx, case, data, width, height
        nl = data.light_pos.shape[0]
        self.prog = ctx.program(vertex_shader=VERTEX_SHADER, fragment_shader=fragment_shader(case, nl))
        p = self.prog
        p["mvp"].write(data.mvp.T.astype(np.float32).tobytes())  # GLSL matrices are column-major
        p["eye"].value = tuple(float(x) for x in data.eye)
        p["light_pos"].write(data.light_pos.tobytes())
        p["light_att"].write(data.light_att.tobytes())
        if case == "rgb":
            p["ambient"].write(data.ambient.tobytes())
            p["light_rgb"].write(data.light_values.tobytes())
        else:
            p["ambient"].write(data.ambient.tobytes())
            p["light_spd"].write(data.light_values.tobytes())
            p["xyz_weights"].write(data.xyz_weights.tobytes())
        self.draws = []
        for mesh in data.meshes:
            vbo = ctx.buffer(mesh.vertices.tobytes())
            ibo = ctx.buffer(mesh.faces.tobytes())
            vao = ctx.vertex_array(p, [(vbo, "3f 3f", "in_pos", "in_normal")], index_buffer=ibo,
                                   index_element_size=4)
            self.draws.append((vao, data.materials[mesh.material], (vbo, ibo)))
        self.colour = ctx.renderbuffer((width, height), components=4, dtype="f4")
        self.depth = ctx.depth_renderbuffer((width, height))
        self.fbo = ctx.framebuffer(color_attachments=[self.colour], depth_attachment=self.depth)
        self.moderngl = moderngl

    def _set_material(self, m: Material) -> None:
        p = self.prog
        for key in ("ka", "kd", "ks"):
            p[key].write(getattr(m, key).tobytes())
        p["shininess"].value = m.shininess
        p["has_spec"].value = m.has_spec

    def frame(self) -> None:
        """Clear + draw + finish."""
        ctx = self.ctx
        self.fbo.use()
        ctx.enable(self.moderngl.DEPTH_TEST)
        ctx.disable(self.moderngl.CULL_FACE)  # two-sided lighting: back faces are drawn too
        bg = self.data.background
        self.fbo.clear(float(bg[0]), float(bg[1]), float(bg[2]), 1.0, depth=1.0)
        for vao, material, _ in self.draws:
            self._set_material(material)
            vao.render(self.moderngl.TRIANGLES)
        ctx.finish()

    def read(self) -> np.ndarray:
        """The float framebuffer as (H, W, 4) float32, row 0 at the top (a view, no copy)."""
        raw = self.fbo.read(components=4, dtype="f4")
        return np.frombuffer(raw, dtype=np.float32).reshape(self.height, self.width, 4)[::-1]

    def release(self) -> None:
        for vao, _, bufs in self.draws:
            vao.release()
            for b in bufs:
                b.release()
        self.fbo.release()
        self.colour.release()
        self.depth.release()
        self.prog.release()


@dataclass
class PeerReport:
    renderer: str
    gl_version: str
    threads: int | None
    triangles: dict[int, int]
    with_readback: dict[tuple[str, int], float]      # ms, median
    without_readback: dict[tuple[str, int], float]   # ms, median
    repeats: int
    best_with_readback: dict[tuple[str, int], float] = field(default_factory=dict)  # ms, min


def measure(subdivisions=(5, 7), width: int = 1920, height: int = 1080, repeats: int = 5,
            scene_name: str = "benchmark") -> PeerReport:
    """Time both cases at each subdivision level; ms per frame, medians of ``repeats``."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    ctx = _create_context()
    try:
        renderer = str(ctx.info.get("GL_RENDERER", ""))
        if "llvmpipe" not in renderer.lower():
            raise RuntimeError(f"the EGL context is {renderer!r}, not llvmpipe")
        with_rb: dict[tuple[str, int], float] = {}
        without_rb: dict[tuple[str, int], float] = {}
        best_rb: dict[tuple[str, int], float] = {}
        tris: dict[int, int] = {}
        for sub in subdivisions:
            for case in CASES:
                data = scene_data(case, int(sub), width, height, scene_name)
                tris[int(sub)] = data.triangles
                r = PeerRenderer(ctx, case, data, width, height)
                try:
                    for _ in range(WARMUP_FRAMES):  # JIT of the shaders, first touch of buffers
                        r.frame()
                        r.read()
                    plain, full = [], []
                    for _ in range(repeats):
                        t = time.perf_counter()
                        r.frame()
                        plain.append(time.perf_counter() - t)
                        t = time.perf_counter()
                        r.frame()
                        image = r.read()
                        full.append(time.perf_counter() - t)
                        del image
                finally:
                    r.release()
                without_rb[(case, int(sub))] = statistics.median(plain) * 1e3
                with_rb[(case, int(sub))] = statistics.median(full) * 1e3
                best_rb[(case, int(sub))] = min(full) * 1e3
        return PeerReport(renderer, str(ctx.info.get("GL_VERSION", "")), llvmpipe_threads(), tris,
                          with_rb, without_rb, repeats, best_rb)
    finally:
        ctx.release()


def paired_ratios(ours, subdivisions=(5, 7), width: int = 1920, height: int = 1080,
                  repeats: int = 5, scene_name: str = "benchmark") -> dict[tuple[str, int], list[float]]:
    """``{(case, subdivisions): [our time / peer time, ...]}``, each ratio from one of our
    frames and one peer frame (with read-back) run back to back, so that both see the same
    load on a shared machine. ``ours(case, subdivisions)`` returns a callable that renders one
    of our frames."""
    ctx = _create_context()
    out: dict[tuple[str, int], list[float]] = {}
    try:
        for sub in subdivisions:
            for case in CASES:
                ours_frame = ours(case, int(sub))
                r = PeerRenderer(ctx, case, scene_data(case, int(sub), width, height, scene_name),
                                 width, height)
                try:
                    for _ in range(WARMUP_FRAMES):
                        r.frame()
                        r.read()
                    ours_frame()
                    ratios = []
                    for _ in range(repeats):
                        t0 = time.perf_counter()
                        ours_frame()
                        t1 = time.perf_counter()
                        r.frame()
                        image = r.read()
                        t2 = time.perf_counter()
                        del image
                        ratios.append((t1 - t0) / (t2 - t1))
                finally:
                    r.release()
                out[(case, int(sub))] = ratios
    finally:
        ctx.release()
    return out


def peer_times(subdivisions=(5, 7), width: int = 1920, height: int = 1080, repeats: int = 5,
               readback: bool = True) -> dict[tuple[str, int], float]:
    """``{(case, subdivisions): ms per frame}`` for case in ("rgb", "spectral").

    With ``readback`` (the default, the number to compare with our engine, whose output is a
    numpy array in memory) a frame includes reading the float framebuffer into numpy;
    ``readback=False`` gives clear + draw + finish only. Use :func:`measure` for both at once.
    """
    report = measure(subdivisions, width, height, repeats)
    return report.with_readback if readback else report.without_readback


# ----------------------------------------------------------------------------- check

def compare_with_engine(subdivisions: int = 5, width: int = 480, height: int = 270,
                        scene_name: str = "benchmark") -> list[str]:
    """Render both cases with the peer and with our engine; describe the differences."""
    from render_speed import SCENES
    from engine import render, scene_from_dict

    scene = scene_from_dict(SCENES[scene_name](subdivisions, width, height))
    lines = []
    ctx = _create_context()
    try:
        for case in CASES:
            r = PeerRenderer(ctx, case, scene_data(case, subdivisions, width, height, scene_name),
                             width, height)
            try:
                r.frame()
                peer = np.array(r.read()[..., :3], dtype=np.float64)
            finally:
                r.release()
            if case == "rgb":
                ours = render(scene, mode="rgb").rgb.astype(np.float64)
                what = "linear sRGB"
            else:
                ours = render(scene, mode="spectral", samples=SAMPLES).xyz.astype(np.float64)
                what = "XYZ"
            diff = np.abs(peer - ours).max(axis=-1)
            rel = diff / np.maximum(np.abs(ours).max(axis=-1), 1e-3)
            lines.append(f"{scene_name}, {CASE_LABELS[case]} ({what}, {width}×{height}, subdivisions "
                         f"{subdivisions}): median |Δ| {np.median(diff):.2e}, mean |Δ| "
                         f"{diff.mean():.2e}, pixels off by > 1 %: {np.mean(rel > 0.01) * 100:.2f} % "
                         f"(mean of ours {ours.mean():.4f}, of the peer {peer.mean():.4f})")
    finally:
        ctx.release()
    return lines


# ----------------------------------------------------------------------------- main

def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="timed frames per case (>= 5 advised)")
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--subdivisions", default="5,7")
    ap.add_argument("--scenes", default="benchmark",
                    help="render_speed.py scenes, comma-separated: benchmark, coverage, many")
    ap.add_argument("--check", action="store_true",
                    help="also compare the peer's images with our engine's (480×270)")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats must be >= 1")

    ok, reason = available()
    if not ok:
        print(f"peer benchmark skipped: {reason}.")
        print("The peer (OpenGL on Mesa's llvmpipe through EGL, headless) is optional; install it with:")
        print(f"    {INSTALL_HINT}")
        return 0

    subs = tuple(int(s) for s in args.subdivisions.split(","))
    names = args.scenes.split(",")
    from render_speed import SCENES

    for name in names:
        if name not in SCENES:
            ap.error(f"--scenes: unknown scene {name!r}; expected some of {', '.join(SCENES)}")
    reports = {name: measure(subs, args.width, args.height, args.repeats, name) for name in names}
    report = reports[names[0]]
    import moderngl

    lp = (f"LP_NUM_THREADS was {_removed_lp_num_threads!r} and was unset"
          if _removed_lp_num_threads is not None else "LP_NUM_THREADS unset")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, moderngl {moderngl.__version__}")
    print(f"GL_RENDERER: {report.renderer}")
    print(f"GL_VERSION: {report.gl_version}")
    print(f"llvmpipe threads: {report.threads if report.threads is not None else 'unknown'} "
          f"({lp}; LIBGL_ALWAYS_SOFTWARE=1, GALLIUM_DRIVER=llvmpipe)")
    print(f"\n{args.width}×{args.height}, per-pixel Blinn-Phong, "
          f"RGBA32F target + depth; ms per frame, median of {report.repeats} after "
          f"{WARMUP_FRAMES} warm-up frames. A frame = clear + draw + ctx.finish(); "
          "\"with read-back\" adds reading the float framebuffer into numpy and is the number "
          "to compare with render_speed.py (our render() returns in-memory arrays).\n")
    print("| scene | triangles | mode | ms with read-back (compare) | ms without read-back | best ms with read-back |")
    print("|---|---:|---|---:|---:|---:|")
    for name, rep in reports.items():
        for sub in subs:
            for case in CASES:
                key = (case, sub)
                print(f"| {name} | {rep.triangles[sub]} | {CASE_LABELS[case]} | {rep.with_readback[key]:.1f} | "
                      f"{rep.without_readback[key]:.1f} | {rep.best_with_readback[key]:.1f} |")
    if args.check:
        print()
        for name in names:
            for line in compare_with_engine(scene_name=name):
                print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
