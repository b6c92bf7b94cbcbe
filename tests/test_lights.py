"""Spot and area lights (issue 14), rendered, against values computed here: the spot cone's
edge at its analytic angle and the smoothstep of its falloff; an area light as the sum of its
K point-light samples (positions from the documented pattern, re-implemented here, each
sample's visibility by analytic ray–sphere tests); its far-field and many-sample limits; the
penumbra's width against the disk's radius.

Conventions (docs/design.md, "Lights and shadows"): a white diffuser lit head-on by a point
light of intensity I has Y = I·f; a spot light multiplies that by its cone factor; an area
light of K samples is K point lights of I/K, each times max(cos θ_l, 0)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import top_camera, top_ground_points
from engine import render, scene_from_dict

KD = 0.5


def make(lights, objects=(), view=4.0, width=64, height=64, ambient=0.0, samples=8):
    ground = {"mesh": "plane", "params": {"size": 30.0, "subdivisions": 3}, "material": "g"}
    return scene_from_dict({
        "render": {"width": width, "height": height, "samples": samples},
        "camera": top_camera(view), "ambient": {"intensity": ambient}, "light": lights,
        "material": {"g": {"kd": KD, "ka": KD}, "b": {"kd": 0.7, "ka": 0.7}},
        "object": [ground, *objects]})


def smoothstep_edge(angle, cone, falloff):
    """The spot factor: 1 up to cone − falloff, 0 from cone on, smoothstep between."""
    if falloff == 0:
        return np.where(angle < cone, 1.0, 0.0)
    t = np.clip((cone - angle) / falloff, 0.0, 1.0)
    return t * t * (3 - 2 * t)


@pytest.mark.parametrize("cone, falloff", [(25.0, 0.0), (25.0, 10.0), (40.0, 40.0)])
def test_spot_cone_edge_and_smoothstep_profile(cone, falloff):
    """A spot light 2 above the plane, pointing down and a little sideways: every pixel is
    kd·I·spot(angle)·cos θ with spot the hard edge or the smoothstep of the angle in
    degrees; the hard edge falls at the analytic angle."""
    W = H = 96
    view = 4.0
    Q = np.array([0.1, 2.0, -0.2])
    axis = np.array([0.15, -1.0, 0.1])
    axis /= np.linalg.norm(axis)
    scene = make([{"type": "spot", "position": Q.tolist(), "direction": axis.tolist(),
                   "cone": cone, "falloff": falloff, "intensity": 1.5}], view=view, width=W, height=H)
    r = render(scene)
    P = top_ground_points(view, W, H)
    to_p = P - Q
    dist = np.linalg.norm(to_p, axis=-1)
    angle = np.degrees(np.arccos(np.clip(np.einsum("...k,k", to_p / dist[..., None], axis), -1, 1)))
    cos_n = Q[1] / dist                                   # N = +y, L = (Q − P)/d
    expected = KD * 1.5 * smoothstep_edge(angle, cone, falloff) * cos_n
    assert (angle < cone).sum() > 500 and (angle > cone).sum() > 500   # the edge is in view
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=2e-6, atol=1e-7)
    if falloff == 0:
        lit = r.xyz[..., 1] > 0
        np.testing.assert_array_equal(lit, angle < cone)
    else:  # the smooth edge is really sampled
        assert ((angle > cone - falloff) & (angle < cone)).sum() > 300


# ------------------------------------------------------------------------------ area lights

def grid_shape(k, aspect=1.0):
    """nx·ny = k with nx/ny closest to aspect (the larger nx on ties)."""
    best = None
    for ny in range(1, k + 1):
        if k % ny == 0:
            nx = k // ny
            err = abs(math.log(nx / ny / aspect))
            if best is None or err < best[0] - 1e-12:
                best = (err, nx, ny)
    return best[1], best[2]


def disk_samples(centre, normal, radius, k):
    """The documented pattern, written out independently: cell centres of an nx × ny grid on
    [−1, 1]², Shirley–Chiu concentric mapping, in the frame u = v × n, v = +y made orthogonal
    to n (+z when n is ±y)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    up = np.array([0.0, 1.0, 0.0]) if abs(n[1]) < 1 - 1e-9 else np.array([0.0, 0.0, 1.0])
    v = up - (up @ n) * n
    v /= np.linalg.norm(v)
    u = np.cross(v, n)
    nx, ny = grid_shape(k)
    pts = []
    for j in range(ny):
        for i in range(nx):
            a, b = 2 * (i + 0.5) / nx - 1, 2 * (j + 0.5) / ny - 1
            if a == 0 and b == 0:
                x = y = 0.0
            elif abs(a) > abs(b):
                x, y = a * math.cos(math.pi / 4 * b / a), a * math.sin(math.pi / 4 * b / a)
            else:
                phi = math.pi / 2 - math.pi / 4 * a / b
                x, y = b * math.cos(phi), b * math.sin(phi)
            pts.append(np.asarray(centre, float) + radius * (x * u + y * v))
    return np.array(pts)


def sphere_hit(points, targets, centre, radius):
    """(P, K) bool: the segment from each point to each target meets the sphere, and (P, K)
    the distance of the segment from the sphere's surface (how ambiguous the test is)."""
    d = targets[None, :, :] - points[:, None, :]
    length = np.linalg.norm(d, axis=-1)
    d = d / length[..., None]
    w = centre - points[:, None, :]
    s = np.einsum("pkc,pkc->pk", w, d)
    closest = np.linalg.norm(w - s[..., None] * d, axis=-1)
    return (closest < radius) & (s > 0) & (s < length), np.abs(closest - radius)


def test_area_light_is_the_sum_of_its_samples():
    """A disk light over a sphere and the plane, 16 samples, inverse-square attenuation: each
    ground pixel is Σ_k kd·(I/K)·max(cos θ_l, 0)·cos θ_k·f_k·V_k with the samples of the
    documented pattern and V_k from ray–sphere tests; pixels whose rays graze the sphere (where
    the tessellated sphere and the true one may differ) are left out."""
    W = H = 80
    view, k, intensity = 5.0, 16, 4.0
    centre, normal, radius = np.array([0.3, 3.0, 0.2]), np.array([0.2, -1.0, 0.1]), 0.9
    ball_c, ball_r = np.array([0.0, 1.0, 0.0]), 0.6
    light = {"type": "area", "shape": "disk", "position": centre.tolist(), "direction": normal.tolist(),
             "radius": radius, "samples": k, "intensity": intensity, "attenuation": [0.0, 0.0, 1.0]}
    sphere = {"mesh": "sphere", "params": {"radius": ball_r, "subdivisions": 5},
              "translate": ball_c.tolist(), "material": "b"}
    r = render(make([light], [sphere], view=view, width=W, height=H))
    ground = r.object_id == 0
    P = top_ground_points(view, W, H)[ground]
    S = disk_samples(centre, normal, radius, k)
    n = normal / np.linalg.norm(normal)
    d = S[None] - P[:, None]                                   # P → sample
    dist = np.linalg.norm(d, axis=-1)
    L = d / dist[..., None]
    lobe = np.maximum(-(L @ n), 0.0)                           # cos θ_l about the light's normal
    cos_p = np.maximum(L[..., 1], 0.0)                         # N = +y
    f = np.minimum(1.0 / dist ** 2, 1.0)
    blocked, margin = sphere_hit(P, S, ball_c, ball_r)
    expected = (KD * intensity / k * lobe * cos_p * f * ~blocked).sum(axis=1)
    clear = margin.min(axis=1) > 2e-3                          # the tessellation's sagitta is < 1e-4
    assert blocked[clear].any(axis=1).sum() > 200 and (blocked[clear].sum(axis=1) < k).sum() > 100
    np.testing.assert_allclose(r.xyz[..., 1][ground][clear], expected[clear], rtol=1e-5, atol=1e-8)


def test_area_light_far_away_is_a_point_light_times_cos():
    """A small rect light 8 above the plane, tilted: like a point light of intensity
    I·cos θ_l at its centre (to (size/distance)² ≈ 1e-6)."""
    W = H = 24
    view = 6.0
    Q = np.array([0.5, 8.0, -0.3])
    n = np.array([0.3, -1.0, 0.2])
    n /= np.linalg.norm(n)
    light = {"type": "area", "shape": "rect", "position": Q.tolist(), "direction": n.tolist(),
             "size": [0.02, 0.01], "samples": 6, "intensity": 100.0, "attenuation": [0.0, 0.0, 1.0]}
    r = render(make([light], view=view, width=W, height=H))
    P = top_ground_points(view, W, H)
    d = Q - P
    dist = np.linalg.norm(d, axis=-1)
    L = d / dist[..., None]
    expected = KD * 100.0 * np.maximum(-(L @ n), 0) * L[..., 1] / dist ** 2
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=1e-5)


def test_area_light_tends_to_a_lambertian_disk():
    """A disk of radius R facing down, h above the point below its centre: as K grows, Y
    tends to kd·E with E = π·(I/A)·R²/(h² + R²) = I/(h² + R²), the irradiance of a
    Lambertian disk of radiance I/A; the error falls with K."""
    R, h, intensity = 1.0, 1.5, 10.0
    errors = []
    for k in (4, 64, 1024):
        light = {"type": "area", "shape": "disk", "position": [0.0, h, 0.0], "direction": [0, -1, 0],
                 "radius": R, "samples": k, "intensity": intensity, "attenuation": [0.0, 0.0, 1.0]}
        r = render(make([light], view=0.01, width=1, height=1))
        errors.append(abs(r.xyz[0, 0, 1] / (KD * intensity / (h * h + R * R)) - 1))
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 1e-3


def test_penumbra_width_grows_with_the_disk_radius():
    """A disk light of radius R at height H right above a sphere whose centre is at height c:
    the penumbra on the plane is about 2R·c/(H − c) wide (similar triangles), so it doubles
    when R doubles. Measured along the row through the shadow's centre."""
    W, Hpx = 120, 24
    view = 0.6          # 0.025 world units a pixel; x from −1.5 to 1.5
    H, c, ball_r = 4.0, 2.0, 0.5
    widths = []
    for R in (0.1, 0.2, 0.4):
        light = {"type": "area", "shape": "disk", "position": [0.0, H, 0.0], "direction": [0, -1, 0],
                 "radius": R, "samples": 256, "intensity": 4.0}
        sphere = {"mesh": "sphere", "params": {"radius": ball_r, "subdivisions": 4},
                  "translate": [0.0, c, 0.0], "material": "b"}
        on = render(make([light], [sphere], view=view, width=W, height=Hpx))
        off = render(make([dict(light, shadows=False)], [sphere], view=view, width=W, height=Hpx))
        row = Hpx // 2
        ground = on.object_id[row] == 0
        y_on, y_off = on.xyz[row, :, 1].astype(float), off.xyz[row, :, 1].astype(float)
        partial = ground & (y_on < y_off * (1 - 1e-6)) & (y_on > 1e-9)
        x = top_ground_points(view, W, Hpx)[row, :, 0]
        right = partial & (x > 0)
        widths.append(x[right].max() - x[right].min() + view / Hpx)   # the pixels' extent
        predicted = 2 * R * c / (H - c)
        assert widths[-1] == pytest.approx(predicted, rel=0.25), (R, widths[-1], predicted)
    assert widths[0] < widths[1] < widths[2]
    assert widths[2] / widths[1] == pytest.approx(2.0, rel=0.2)
