"""Exact visibility by ray casting, written independently of the engine (numpy), and the
shadow-accuracy measure of issue 14: tests/test_shadows.py and benchmarks/shadows.py use it.

A scene here is a ground plane y = 0 (facing +y) and occluders above it; the reference
visibility of a ground point is whether the segment to the light (or the ray towards a
directional light) meets an occluder triangle, Möller–Trumbore in numpy."""

from __future__ import annotations

import math

import numpy as np


def camera_rays(eye, target, up, fov_deg, width, height):
    """(H, W, 3) unit directions through the pixel centres of a perspective look-at camera
    (vertical fov), raster row 0 at the top (docs/design.md's conventions)."""
    eye = np.asarray(eye, float)
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    t = math.tan(math.radians(fov_deg) / 2.0)
    xn = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * t * width / height
    yn = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * t
    xn, yn = np.meshgrid(xn, yn, indexing="xy")
    d = forward + xn[..., None] * right + yn[..., None] * true_up
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def ground_points(eye, rays):
    """(H, W, 3) where each ray meets the plane y = 0 (NaN where it does not, t ≤ 0)."""
    eye = np.asarray(eye, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -eye[1] / rays[..., 1]
    t = np.where(t > 0, t, np.nan)
    return eye + t[..., None] * rays


def occluded(points, triangles, light, directional=False, chunk=4096):
    """(P,) bool: the way from each point (P, 3) to the light meets one of ``triangles``
    (T, 3, 3) at 0 < t < distance (any t > 0 for a directional light; ``light`` is then the
    unit vector towards it). Points are first culled against the triangles' bounding
    sphere."""
    points = np.asarray(points, float)
    out = np.zeros(points.shape[0], dtype=bool)
    tri = np.asarray(triangles, float)
    centre = tri.reshape(-1, 3).mean(axis=0)
    radius = np.linalg.norm(tri.reshape(-1, 3) - centre, axis=1).max() * (1 + 1e-9)
    if directional:
        d = np.broadcast_to(np.asarray(light, float), points.shape)
        t_end = np.full(points.shape[0], np.inf)
    else:
        d = np.asarray(light, float) - points
        t_end = np.linalg.norm(d, axis=1)
        d = d / t_end[:, None]
    # bounding sphere: distance from the centre to the segment
    w = centre - points
    s = np.clip(np.einsum("ij,ij->i", w, d), 0.0, t_end)
    near = np.linalg.norm(points + s[:, None] * d - centre, axis=1) <= radius
    idx = np.flatnonzero(near)
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    for start in range(0, idx.size, chunk):
        k = idx[start:start + chunk]
        o, dd, te = points[k][:, None, :], d[k][:, None, :], t_end[k][:, None]
        p = np.cross(dd, e2[None])
        det = np.einsum("tk,ptk->pt", e1, p)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            sv = o - v0[None]
            u = np.einsum("ptk,ptk->pt", sv, p) * inv
            q = np.cross(sv, e1[None])
            v = np.einsum("ptk,ptk->pt", dd, q) * inv
            t = np.einsum("tk,ptk->pt", e2, q) * inv
        hit = (det != 0) & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < te)
        out[k] = hit.any(axis=1)
    return out


def boundary_band(mask, valid):
    """(H, W) bool: pixels within one pixel (8-neighbourhood) of a pixel of the other state
    of ``mask`` (among ``valid`` pixels)."""
    h, w = mask.shape
    band = np.zeros_like(mask)
    pad = np.pad(mask, 1, mode="edge")
    vpad = np.pad(valid, 1, mode="constant")
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            nb = pad[1 + di:1 + di + h, 1 + dj:1 + dj + w]
            nv = vpad[1 + di:1 + di + h, 1 + dj:1 + dj + w]
            band |= nv & (nb != mask)
    return band & valid


def shadow_errors(shadowed, reference, valid):
    """(wrong pixels outside the 1-pixel band, pixels in the band, valid pixels)."""
    band = boundary_band(reference, valid)
    wrong = valid & ~band & (shadowed != reference)
    return int(wrong.sum()), int(band.sum()), int(valid.sum())
