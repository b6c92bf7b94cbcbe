"""The lecture gallery's figures of the five generic problems of interpolated shading, each
beside its remedy (docs/shading.md, "Interpolation problems"). Each figure renders the
scenes of :mod:`engine.tools.shading_problems` at the gallery's panel size, and its caption
states the numbers measured there; :data:`FIGURES` goes after ``shading`` in
:data:`engine.tools.lecture.FIGURES`.
"""

from __future__ import annotations

from .gallery import Context, Figure, FigureSpec


def _size(ctx: Context) -> int:
    return ctx.size | 1


def _g(x: float) -> str:
    return f"{x:.3g}"


def fig_silhouette(ctx: Context) -> Figure:
    """A coarse sphere's outline stays polygonal under any shading."""
    from .shading_problems import silhouette

    p = silhouette(subdivisions=(1, 3), size=_size(ctx))
    rows = p.numbers["rows"]
    name = ctx.save("silhouette.png", list(p.images.values()), columns=3)
    coarse, fine = rows
    return Figure(
        "silhouette", "Polygon silhouette",
        "Interpolated shading smooths the inside of a polygonal mesh but cannot move its edges: "
        "the outline stays the polygon's under flat, Gouraud and Phong shading alike; the "
        "remedy is more triangles.",
        f"Top: a {coarse['faces']}-triangle icosphere, flat, Gouraud, Phong; bottom: "
        f"{fine['faces']} triangles. The three shadings cover the same pixels "
        f"({'yes' if coarse['same_mask'] and fine['same_mask'] else 'NO'}). Pixels off the "
        f"true disc: {coarse['pixels_off_disc']} with {coarse['faces']} triangles, "
        f"{fine['pixels_off_disc']} with {fine['faces']}; the outline's largest gap from the "
        f"circle: {coarse['max_gap_px']} px against {fine['max_gap_px']} px.",
        (name,), {"rows": rows}, data={"problem": p})


def fig_affine(ctx: Context) -> Figure:
    """Affine (screen-space) against perspective-correct interpolation."""
    from .shading_problems import perspective

    p = perspective(size=_size(ctx))
    n = p.numbers
    name = ctx.save("affine.png", list(p.images.values()), columns=3)
    return Figure(
        "affine", "Perspective distortion",
        "interpolation = \"affine\" interpolates in screen space, as early hardware did; "
        "perspective-correct interpolation (the default) interpolates a/w and 1/w and divides, "
        "which is linear on the surface itself.",
        f"A Gouraud plane of 2 × 2 quads at a slant, vertices alternately bright and dark: "
        f"perspective-correct, affine, |ΔY| × 5; then a checker texture on the plane primitive "
        f"(two triangles), perspective-correct and affine. Gouraud: largest |ΔY| "
        f"{_g(n['max_dY'])}, mean {_g(n['mean_dY'])} over {n['pixels']} pixels; texture: "
        f"{100 * n['texel_changed']:.0f} % of the plane's pixels show the other colour, the "
        f"rows of texels bent and broken at the diagonal; the same pixels are covered.",
        (name,), dict(n), data={"problem": p})


def fig_scanline(ctx: Context) -> Figure:
    """Scanline Gouraud changes as a quad turns on screen; barycentric does not."""
    from .shading_problems import orientation

    p = orientation(angles=(0, 15, 30, 45, 60, 75, 90), size=_size(ctx))
    rows = p.numbers["rows"]
    name = ctx.save("scanline.png", list(p.images.values()))
    table = ", ".join(f"{r['angle']}° {_g(r['scanline_max_dY'])}" for r in rows)
    worst = max(r["barycentric_max_dY"] for r in rows)
    return Figure(
        "scanline", "Orientation dependence",
        "gouraud = \"scanline\" interpolates a polygon's vertex values along its edges and then "
        "across each scanline (the classical Gouraud algorithm): the result depends on how the "
        "polygon lies on screen. The default interpolates each triangle with its barycentrics "
        "and depends only on the triangulation.",
        f"One quad, barycentric and scanline, unturned and turned 45°. Largest |ΔY| against the "
        f"unturned quad's rule, mapped back into the quad: scanline {table}; barycentric at "
        f"most {worst:.1e} at every angle.",
        (name,), {"rows": rows}, data={"problem": p})


def fig_t_junction(ctx: Context) -> Figure:
    """A T-junction's shading jump and crack, and the fix."""
    from .shading_problems import t_junction

    p = t_junction(size=_size(ctx))
    n = p.numbers
    name = ctx.save("t-junction.png", list(p.images.values()))
    return Figure(
        "t-junction", "Shared vertices: T-junctions",
        "A vertex on a neighbour's edge that the neighbour does not use: the two sides "
        "interpolate along different edges, so the shading jumps, and a vertex a rounding "
        "error off the edge leaves a crack; splitting the edge at the vertex "
        "(fix_t_junctions = true) removes both.",
        f"Gouraud under a light close above the T vertex M. Jump across the edge at M: "
        f"{_g(n['T-junction dY at M'])} (the vertex values' jump "
        f"{_g(n['vertex jump |Y_M - (Y_P+Y_Q)/2|'])}); fixed: {_g(n['fixed dY at M'])}. "
        f"With M 1e-9 below the edge, {n['T-junction crack pixels (offset -1e-09)']} of the "
        f"row's {n['row pixels']} pixels are uncovered (the top-left rule leaves the row to the "
        f"triangles below, which miss it); on the edge "
        f"{n['T-junction crack pixels (offset 0)']}; after the fix "
        f"{n['fixed crack pixels (offset -1e-09)']}.",
        (name,), dict(n), data={"problem": p})


def fig_corrugated(ctx: Context) -> Figure:
    """Averaged normals of a zigzag all point up."""
    from .shading_problems import corrugated

    p = corrugated(size=_size(ctx))
    n = p.numbers
    name = ctx.save("corrugated.png", list(p.images.values()), columns=4)
    return Figure(
        "corrugated", "Unrepresentative vertex normals",
        "A corrugated sheet sampled only at its ridges and valleys: every vertex normal averaged "
        "from its faces points straight up, so Gouraud and Phong render it flat. Normals from "
        "the surface definition are exact but level there too; a mesh that samples the slopes "
        "shows the corrugation.",
        f"Top: flat shading, Gouraud with averaged and angle-weighted normals, Phong with "
        f"surface normals (2 segments a period); bottom: 8 segments, surface and averaged "
        f"normals. Largest angle of an inner vertex normal from +y: "
        f"{_g(n['average: max normal angle from +y (deg)'])}° averaged, "
        f"{_g(n['angle: max normal angle from +y (deg)'])}° angle-weighted, "
        f"{_g(n['surface: max normal angle from +y (deg)'])}° surface; Y spread over the "
        f"middle of the sheet: flat {_g(n['flat: Y spread'])}, averaged "
        f"{_g(n['average: Y spread'])}, surface {_g(n['surface: Y spread'])}; 8 segments, "
        f"surface normals: {_g(n['surface, segments 8: Y spread'])}.",
        (name,), dict(n), data={"problem": p})


FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("silhouette", "Polygon silhouette", fig_silhouette),
    FigureSpec("affine", "Perspective distortion", fig_affine),
    FigureSpec("scanline", "Orientation dependence", fig_scanline),
    FigureSpec("t-junction", "Shared vertices: T-junctions", fig_t_junction),
    FigureSpec("corrugated", "Unrepresentative vertex normals", fig_corrugated),
)
"""The five problems, in the lecture's order."""
