"""The printable mission sheet (matplotlib: .png, .svg, .pdf): what an operator attaches to a flight approval.

One A4 landscape page: a top view of the route over the footprints, the altitude profile along
the route (under each metre of it, the tallest building top within the clearance band), and
the figures. The SVG keeps its text as text and names its key artists (``mp-profile-route``,
``mp-profile-obstacles``, ...) so that the sheet can be checked, not only looked at.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import matplotlib as mpl
import numpy as np
import shapely
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.patches import Circle, Patch
from matplotlib.patches import Polygon as PolygonPatch
from matplotlib.transforms import ScaledTranslation
from shapely.geometry import shape

from geo.city import City
from missionplan import __version__
from missionplan.views import zones as airspace
from missionplan.views.panel import (
    BACK,
    CLOSEST,
    FENCE,
    HEIGHT_COLOURS,
    REJECTED,
    ROUTE,
    RTL,
    VOLUME,
    info_rows,
    warning_lines,
)
from missionplan.views.scene import (
    FloatArray,
    Profile,
    Scene,
    ViewError,
    altitude_profile,
    build_scene,
    ground_distance,
    height_range,
    place_labels,
)

FORMATS = (".png", ".svg", ".pdf")
A4_LANDSCAPE = (11.69, 8.27)
MAX_LABELS = 40  # waypoint numbers are written up to this many waypoints
ZONE_LINE_PT = 8.0  # a 6.5 pt line of the zone table, with its spacing
MAX_ZONE_LINES = 22  # the zone table's lines at most; the map lists every zone
# the zone table's columns: where each starts (axes fraction) and how many characters it wraps at
ZONE_COLUMNS = (
    ("zone", 0.015, 40),
    ("restriction", 0.2, 22),
    ("status", 0.32, 30),
    ("limits", 0.47, 52),
    ("when", 0.72, 62),
)


def render_sheet(
    doc: Mapping[str, Any],
    city: City,
    path: str | os.PathLike[str],
    *,
    geojson: Mapping[str, Any] | None = None,
    dpi: int = 150,
) -> Path:
    """Write the mission sheet; the format follows the suffix (.png, .svg or .pdf). Returns the path."""
    target = Path(path)
    if target.suffix.lower() not in FORMATS:
        raise ViewError(f"{target}: a mission sheet is .png, .svg or .pdf, not {target.suffix or 'no suffix'!r}")
    scene = build_scene(doc, city, geojson=geojson)
    # text stays text in SVG, no vertex is simplified away, and ids do not change from run to run
    with mpl.rc_context({"svg.fonttype": "none", "path.simplify": False, "svg.hashsalt": "missionplan"}):
        fig = sheet_figure(scene)
        metadata = {"Date": None} if target.suffix.lower() == ".svg" else {}
        try:
            fig.savefig(target, dpi=dpi, metadata=metadata)
        except OSError as exc:
            raise ViewError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target


def sheet_figure(scene: Scene) -> Figure:
    fig = Figure(figsize=A4_LANDSCAPE)
    fig.set_layout_engine(ConstrainedLayoutEngine(rect=(0, 0.02, 1, 0.98)))  # the footer line below
    rows = _zone_rows(scene) if airspace.airspace(scene.doc) is not None else None
    if rows is None:  # without --airspace the sheet is as it always was
        grid = fig.add_gridspec(2, 2, height_ratios=(1.55, 1.0), width_ratios=(1.25, 1.0))
    else:  # the zones get a full-width row of their own, as tall as their lines (the figures column is full)
        lines = min(MAX_ZONE_LINES, 3 + sum(max(len(c) for c in r) for r in rows))
        share = (lines * ZONE_LINE_PT + 24.0) / (A4_LANDSCAPE[1] * 72 * 0.9)
        grid = fig.add_gridspec(3, 2, height_ratios=(1.55, 1.0, 2.55 * share / (1 - share)), width_ratios=(1.25, 1.0))
    top, table, prof = fig.add_subplot(grid[0, 0]), fig.add_subplot(grid[0, 1]), fig.add_subplot(grid[1, :])
    doc = scene.doc
    fig.suptitle(
        f"Mission sheet: {doc.get('algorithm', 'plan')} over {Path(scene.city.source).name}",
        fontsize=13,
        fontweight="bold",
    )
    _top_view(top, scene)
    _table(table, scene)
    _profile(prof, scene, altitude_profile(scene.route, scene.near_enu, scene.band_m, ground=scene.ground))
    if rows is not None:
        _zone_table(fig.add_subplot(grid[2, :]), scene, rows)
    origin = doc["frame"]["origin"]
    fig.text(
        0.005,
        0.003,
        f"missionplan {__version__} · rendered {datetime.now(UTC):%Y-%m-%d %H:%M} UTC · "
        f"frame: azimuthal equidistant on home {origin['lat']:.7f}, {origin['lon']:.7f}; "
        "altitudes in metres above home's ground · checked by: ____________  date: ________",
        fontsize=6.5,
        color="#444",
    )
    return fig


def _top_view(ax: Axes, scene: Scene) -> None:
    out, back = scene.legs
    lo, hi = scene.route[:, :2].min(axis=0), scene.route[:, :2].max(axis=0)
    pad = max(40.0, 0.08 * float((hi - lo).max()))
    window = shapely.box(lo[0] - pad, lo[1] - pad, hi[0] + pad, hi[1] + pad)
    b = scene.near_enu
    shown = np.flatnonzero(shapely.intersects(b.footprints, window)) if len(b) else np.zeros(0, int)
    rings = [ring for i in shown for ring in _exteriors(b.footprints[i])]
    # coloured as the map is: each building's own height, on the scale of the file's lowest to highest
    tops = scene.city.buildings.tops[scene.near]
    heights = [float(tops[i]) for i in shown for _ in _exteriors(b.footprints[i])]
    low, high = height_range(scene.city.buildings)
    norm = Normalize(low, high if high > low else low + 1.0)
    polys = PolyCollection(
        rings,
        array=np.asarray(heights),
        cmap=HEIGHT_COLOURS,
        norm=norm,
        edgecolors="#33334d",
        linewidths=0.3,
        alpha=0.8,
        zorder=1,
    )
    polys.set_gid("mp-top-buildings")
    ax.add_collection(polys)
    holes = [np.asarray(h.coords)[:, :2] for i in shown for p in _parts(b.footprints[i]) for h in p.interiors]
    if holes:  # courtyards are open ground
        ax.add_collection(PolyCollection(holes, facecolors="white", edgecolors="#33334d", linewidths=0.3, zorder=1))
    bar = ax.figure.colorbar(polys, ax=ax, shrink=0.6, pad=0.01, aspect=30)
    bar.set_label("building height (m)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    for r in scene.rejected:
        if r.geometry is not None:
            g = shapely.transform(r.geometry, scene.frame.transform_coords)
            for xy in _outlines(g):
                ax.plot(xy[:, 0], xy[:, 1], color=REJECTED, lw=1.2, ls="--", zorder=2)
    _zones_top(ax, scene)
    _overlays(ax, scene)
    (line,) = ax.plot(out[:, 0], out[:, 1], color=ROUTE, lw=2.2, zorder=5, label="route")
    line.set_gid("mp-top-route")
    if back is not None:
        ax.plot(back[:, 0], back[:, 1], color=BACK, lw=1.8, ls="--", zorder=5, label="the way back")
    ax.plot(scene.route[:, 0], scene.route[:, 1], "o", ms=3.5, mfc="white", mec="#7a0c0e", zorder=6)
    labels = place_labels(scene.route)
    if len(scene.route) <= MAX_LABELS:
        for p, label in zip(scene.route, labels, strict=True):
            if label is None:
                continue
            ax.annotate(
                f"{label}: {p[2]:.0f} m",
                p[:2],
                xytext=(4, 3),
                textcoords="offset points",
                fontsize=6.5,
                zorder=7,
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75},
            )
    goal = np.array([scene.doc["goal"]["e"], scene.doc["goal"]["n"]])
    ax.plot(0, 0, "o", ms=9, color="#2a7d2a", mec="white", zorder=8, label="home (H)")
    ax.plot(*goal, "s", ms=8, color="#1a1a1a", mec="white", zorder=8, label="goal (G)")
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east of home (m)", fontsize=8)
    ax.set_ylabel("north of home (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title("Top view (north up)", fontsize=10, loc="left")
    span = float((hi - lo).max() + 2 * pad)
    size = _nice(span / 5)
    # a scale bar (the ticks are metres too, but a bar reads at a glance) in the corner farthest from the
    # route, the legend in the next one
    inset = 0.04 * span
    corners: list[tuple[float, float, Literal["lower left", "lower right", "upper left", "upper right"]]] = [
        (lo[0] - pad + inset, lo[1] - pad + inset, "lower left"),
        (hi[0] + pad - inset - size, lo[1] - pad + inset, "lower right"),
        (lo[0] - pad + inset, hi[1] + pad - 2 * inset, "upper left"),
        (hi[0] + pad - inset - size, hi[1] + pad - 2 * inset, "upper right"),
    ]
    path = shapely.LineString(scene.route[:, :2]) if len(scene.route) > 1 else shapely.Point(scene.route[0, :2])
    corners.sort(key=lambda c: -shapely.distance(shapely.box(c[0], c[1], c[0] + size, c[1] + inset), path))
    x0, y0 = corners[0][0], corners[0][1]
    ax.legend(loc=corners[1][2], fontsize=6.5, framealpha=0.85)
    ax.plot([x0, x0 + size], [y0, y0], color="black", lw=3, solid_capstyle="butt", zorder=10)
    box = {"boxstyle": "square,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8}
    ax.text(x0 + size / 2, y0 + 0.012 * span, f"{size:g} m", ha="center", va="bottom", fontsize=7, zorder=10, bbox=box)


def _overlays(ax: Axes, scene: Scene) -> None:
    doc, frame = scene.doc, scene.frame
    fence = doc.get("fence")
    if isinstance(fence, Mapping) and fence.get("polygon"):
        lat, lon = np.asarray(fence["polygon"], float).T
        e, n = frame.lonlat_to_en(lon, lat)
        ax.plot(np.append(e, e[0]), np.append(n, n[0]), color=FENCE, lw=1.2, ls="--", zorder=3, label="geofence")
    volumes = doc.get("volumes")
    if isinstance(volumes, Mapping):
        for f in volumes.get("features") or []:
            try:
                g = shapely.transform(shape(f["geometry"]), frame.transform_coords)
            except Exception:  # a malformed volume is left out rather than breaking the sheet
                continue
            for xy in _outlines(g):
                ax.plot(xy[:, 0], xy[:, 1], color=VOLUME, lw=0.9, zorder=3)
    c = scene.closest
    if c is not None:
        ax.plot(
            [c.route_point[0], c.building_point[0]],
            [c.route_point[1], c.building_point[1]],
            color=CLOSEST,
            lw=2,
            zorder=9,
            label=f"smallest clearance {c.reported:.2f} m",
        )
        ax.plot(*c.route_point[:2], "o", ms=9, mfc="none", mec=CLOSEST, mew=2, zorder=9)
    rtl = doc.get("failsafe_rtl")
    if scene.rtl_building is not None and isinstance(rtl, Mapping):
        w = np.asarray(rtl["worst_point_enu"], float)
        ax.plot([w[0], 0], [w[1], 0], color=RTL, lw=1.4, ls=":", zorder=4, label="failsafe RTL (unsafe)")
        ax.plot(w[0], w[1], "o", ms=7, mfc="#ffd400", mec=RTL, zorder=9)
        g = shapely.transform(scene.city.buildings.footprints[scene.rtl_building], frame.transform_coords)
        for xy in _outlines(g):
            ax.plot(xy[:, 0], xy[:, 1], color=RTL, lw=1.8, zorder=4)


def _profile(ax: Axes, scene: Scene, prof: Profile) -> None:
    doc = scene.doc
    params = doc.get("params") or {}
    min_alt, max_alt = float(params.get("min_alt", 0.0)), float(params.get("max_alt", 120.0))
    floor = min(0.0, float(prof.ground.min())) - 2.0 if scene.ground is not None else 0.0
    if scene.ground is not None:  # the DEM's ground along the route, buildings standing on it
        ax.fill_between(
            prof.s, floor, prof.ground, color="#b08d57", alpha=0.6, lw=0, zorder=1, label="the ground (the plan's DEM)"
        )
    ax.fill_between(prof.s, prof.ground, prof.tallest, color="#9a9a9a", alpha=0.8, lw=0, zorder=1)
    (obstacles,) = ax.plot(
        prof.s,
        prof.tallest,
        color="#5a5a5a",
        lw=0.7,
        zorder=2,
        label=f"tallest building top within {scene.band_m:g} m of the route",
    )
    obstacles.set_gid("mp-profile-obstacles")
    (route,) = ax.plot(
        prof.waypoint_s,
        prof.waypoint_alt,
        "-o",
        color=ROUTE,
        lw=2,
        ms=3.5,
        mfc="white",
        mec="#7a0c0e",
        zorder=5,
        label="route altitude",
    )
    route.set_gid("mp-profile-route")
    # the mission takes off straight up at home and lands straight down at the end
    ends = [(prof.waypoint_s[0], prof.waypoint_alt[0])]
    if (doc.get("mission") or {}).get("end", "land") not in ("none", "rtl-direct"):
        ends.append((prof.waypoint_s[-1], prof.waypoint_alt[-1]))
    for k, (s, z) in enumerate(ends):
        base = float(np.interp(s, prof.s, prof.ground))  # from and to the ground under it
        ax.plot([s, s], [base, z], color=ROUTE, lw=1.2, ls="--", zorder=4, label="takeoff, landing" if k == 0 else None)
    if len(prof.waypoint_s) <= MAX_LABELS:
        for s, z, label in zip(prof.waypoint_s, prof.waypoint_alt, place_labels(scene.route), strict=True):
            if label is not None:
                ax.annotate(label, (s, z), xytext=(0, 5), textcoords="offset points", ha="center", fontsize=6.5)
    top = max(float(prof.route_alt.max()), float(prof.tallest.max(initial=0.0)), min_alt) * 1.25 + 3.0
    if scene.ground is None:
        ax.axhline(min_alt, color=FENCE, lw=1, ls="--", zorder=3, label=f"min altitude {min_alt:g} m").set_gid(
            "mp-profile-min-alt"
        )
    else:  # the limits are above the ground under the route
        ax.plot(
            prof.s,
            prof.ground + min_alt,
            color=FENCE,
            lw=1,
            ls="--",
            zorder=3,
            label=f"min altitude {min_alt:g} m above the ground",
            gid="mp-profile-min-alt",
        )
    if max_alt <= top * 1.5:
        top = max(top, max_alt * 1.05)
        ceiling = prof.ground + max_alt if scene.ground is not None else np.full(len(prof.s), max_alt)
        above = " above the ground" if scene.ground is not None else ""
        ax.plot(
            prof.s,
            ceiling,
            color=FENCE,
            lw=1,
            ls="-.",
            zorder=3,
            gid="mp-profile-max-alt",
            label=f"max altitude {max_alt:g} m{above}",
        )
    else:
        ax.text(
            0.995,
            0.97,
            f"max altitude {max_alt:g} m (above the frame)",
            transform=ax.transAxes,
            ha="right",
            va="top",
            fontsize=7,
            color=FENCE,
        )
    rtl = doc.get("failsafe_rtl")
    if isinstance(rtl, Mapping) and rtl.get("return_alt_m") is not None:
        ret = float(rtl["return_alt_m"])
        verdict = "safe" if rtl.get("safe") else f"unsafe: needs {rtl.get('needed_return_alt_m')} m"
        ax.axhline(ret, color=RTL, lw=1, ls=":", zorder=3, label=f"failsafe RTL return altitude {ret:g} m ({verdict})")
        top = max(top, ret * 1.1)
    c = scene.closest
    if c is not None:
        s = ground_distance(scene.route)[c.segment] + float(np.hypot(*(c.route_point - scene.route[c.segment])[:2]))
        ax.axvline(s, color=CLOSEST, lw=1.2, zorder=4)
        ax.annotate(
            f"smallest clearance {c.label}",
            (s, c.route_point[2]),
            xytext=(6, 16) if s < 0.6 * float(prof.s[-1]) else (-6, 16),  # the text stays inside the axes
            ha="left" if s < 0.6 * float(prof.s[-1]) else "right",
            textcoords="offset points",
            fontsize=7,
            color="#8a008a",
            zorder=8,
            bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "none", "alpha": 0.85},
        )
    _zone_bands(ax, scene, prof, top)
    for k in scene.stops:
        if 0 < k < len(prof.waypoint_s) - 1:
            ax.axvline(prof.waypoint_s[k], color=BACK, lw=1, ls="--", zorder=3, label="goal: the way back starts")
    length = max(float(prof.s[-1]), 1.0)
    ax.set_xlim(-0.01 * length, 1.01 * length)  # the takeoff and landing lines stay inside
    ax.set_ylim(floor, top)
    ax.set_xlabel("distance along the route over the ground (m)", fontsize=8)
    ax.set_ylabel("altitude above home (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    ax.set_title("Altitude profile", fontsize=10, loc="left")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=6.5, ncols=3, framealpha=0.85)


def _table(ax: Axes, scene: Scene) -> None:
    ax.axis("off")
    ax.set_title("Figures", fontsize=10, loc="left")
    y = 1.0
    step = 0.043
    for label, value in info_rows(scene):
        lines = textwrap.wrap(value, 58) or [""]
        ax.text(0.0, y, label, fontsize=7.5, fontweight="bold", va="top", transform=ax.transAxes)
        ax.text(0.27, y, "\n".join(lines), fontsize=7.5, va="top", transform=ax.transAxes, linespacing=1.25)
        y -= step * len(lines) + 0.012
    warnings = warning_lines(scene)
    if warnings:
        text = "\n".join(textwrap.fill(w, 80, initial_indent="• ", subsequent_indent="  ") for w in warnings)
        ax.text(0.0, y - 0.01, "Warnings\n" + text, fontsize=7, color="#a00000", va="top", transform=ax.transAxes)


def _zones_top(ax: Axes, scene: Scene) -> None:
    """Each zone volume as a filled outline, coloured by restriction; the zone fence's exclusions as outlines."""
    frame = scene.frame
    labelled: set[str] = set()
    for i, z in enumerate(airspace.zones(scene.doc)):
        status = str(z.get("status", ""))
        applies = status != airspace.NOT_APPLICABLE
        colour = airspace.colour(z.get("restriction"))
        key = str(z.get("restriction")) if applies else airspace.NOT_APPLICABLE
        for k, v in enumerate(z.get("volumes") or []):
            ring = np.asarray(v.get("outline") or [], float).reshape(-1, 2)
            if len(ring) < 3:
                continue
            e, n = frame.lonlat_to_en(ring[:, 0], ring[:, 1])
            patch = PolygonPatch(
                np.column_stack([e, n]),
                closed=True,
                facecolor=colour if applies else "none",
                edgecolor=colour,
                alpha=0.35 if applies else 0.7,
                hatch=None if applies else "////",
                linestyle="-" if applies else "--",
                linewidth=2.0 if status == "crossed" else 1.0,
                zorder=2,
                label=None if key in labelled else _zone_key(key),
            )
            labelled.add(key)
            patch.set_gid(f"mp-top-zone-{i}-{k}")
            ax.add_patch(patch)
            mark = " (crossed)" if status == "crossed" else ""
            ax.annotate(
                f"{z.get('identifier', '?')}{mark}",
                (float(np.mean(e[:-1])), float(np.mean(n[:-1]))),
                ha="center",
                va="center",
                fontsize=6,
                color="#222",
                zorder=7,
                annotation_clip=True,  # a zone beyond the frame is not labelled in the margin
                bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": colour, "lw": 0.6, "alpha": 0.8},
            )
    for k, x in enumerate(airspace.exclusions(scene.doc)):
        style = {"edgecolor": airspace.ZONE_FENCE, "facecolor": "none", "linestyle": ":", "linewidth": 1.4, "zorder": 3}
        style["label"] = "zone fence exclusion" if k == 0 else None
        if x.circle is not None:
            ce, cn = frame.lonlat_to_en(np.array([x.circle[1]]), np.array([x.circle[0]]))
            fence: Patch = Circle((float(ce[0]), float(cn[0])), x.circle[2], **style)
        else:
            lat, lon = np.asarray(x.polygon, float).T
            e, n = frame.lonlat_to_en(lon, lat)
            fence = PolygonPatch(np.column_stack([e, n]), closed=True, **style)
        fence.set_gid(f"mp-top-zone-fence-{k}")
        ax.add_patch(fence)


def _zone_key(key: str) -> str:
    if key == airspace.NOT_APPLICABLE:
        return "zone not applicable at the flight's time"
    return f"zone: {airspace.RESTRICTION_WORDS.get(key, key)}"


def _zone_bands(ax: Axes, scene: Scene, prof: Profile, top: float) -> None:
    """Where the route's ground track runs through an applicable zone: the zone's band, floor to ceiling.

    The band is what the route must stay out of (or may fly in, for a zone it may cross) there.
    """
    params = scene.doc.get("params") or {}
    cum = ground_distance(scene.route)
    segments = [shapely.LineString(scene.route[j : j + 2, :2]) for j in range(len(scene.route) - 1)]
    unplaced: list[str] = []
    for i, z in enumerate(airspace.zones(scene.doc)):
        if z.get("status") == airspace.NOT_APPLICABLE:
            continue
        for k, v in enumerate(z.get("volumes") or []):
            ring = np.asarray(v.get("outline") or [], float).reshape(-1, 2)
            if len(ring) < 3:
                continue
            outline = shapely.Polygon(np.column_stack(scene.frame.lonlat_to_en(ring[:, 0], ring[:, 1])))
            spans = _spans(segments, cum, outline)
            if not spans:
                continue
            lower, lower_agl, why_lower = airspace.limit_above_home(str(v.get("lower", "")), params)
            upper, upper_agl, why_upper = airspace.limit_above_home(str(v.get("upper", "")), params)
            unplaced += [f"{z.get('identifier')}: {why}" for why in (why_lower, why_upper) if why]
            for m, (s0, s1) in enumerate(spans):
                xs = np.concatenate([[s0], prof.s[(prof.s > s0) & (prof.s < s1)], [s1]])
                ground = np.interp(xs, prof.s, prof.ground)
                lo = ground + (lower or 0.0) if lower_agl else np.full(len(xs), lower or 0.0)
                hi = (
                    np.full(len(xs), 10 * top)
                    if upper is None
                    else ground + upper
                    if upper_agl
                    else np.full(len(xs), upper)
                )
                band = ax.fill_between(
                    xs,
                    lo,
                    hi,
                    color=airspace.colour(z.get("restriction")),
                    alpha=0.18,
                    lw=0.8,
                    zorder=0,
                    label=f"zone {z.get('identifier')}: {v.get('lower')} - {v.get('upper')}" if m == 0 else None,
                )
                band.set_gid(f"mp-profile-zone-{i}-{k}-{m}")
    if unplaced:
        ax.text(
            0.995,
            0.03,
            "zone limits not drawn where unknown: " + "; ".join(unplaced),
            transform=ax.transAxes,
            ha="right",
            fontsize=6.5,
            color="#444",
        )


def _spans(segments: list[shapely.LineString], cum: FloatArray, outline: shapely.Polygon) -> list[tuple[float, float]]:
    """The stretches (distance along the route over the ground) that run inside an outline, per segment
    so that a way back over the same ground counts again."""
    out: list[tuple[float, float]] = []
    for j, seg in enumerate(segments):
        if seg.length == 0:
            continue
        inside = shapely.intersection(seg, outline)
        for part in getattr(inside, "geoms", [inside]):
            if part.geom_type != "LineString" or part.length == 0:
                continue
            a, b = (float(cum[j]) + seg.project(shapely.Point(c)) for c in (part.coords[0], part.coords[-1]))
            out.append((min(a, b), max(a, b)))
    return out


def _zone_rows(scene: Scene) -> list[list[list[str]]]:
    """Per zone, its cells (identifier, restriction, status, limits, when) wrapped to their columns."""
    rows = []
    for z in airspace.zones(scene.doc):
        distance = airspace.distance_text(z)
        cells = [
            airspace.label(z),
            str(z.get("restriction", "")),
            str(z.get("status", "")) + (f", {distance}" if distance != "-" else ""),
            "; ".join(airspace.limits(z)),
            str(z.get("when") or ""),
        ]
        rows.append([textwrap.wrap(c, w) or [""] for c, (_, _, w) in zip(cells, ZONE_COLUMNS, strict=True)])
    return rows


def _zone_table(ax: Axes, scene: Scene, rows: list[list[list[str]]]) -> None:
    """The zones, one row each: identifier, restriction, status, limits, when it applies."""
    ax.axis("off")
    ax.set_title("UAS zones", fontsize=10, loc="left")
    listed = airspace.zones(scene.doc)
    section = airspace.airspace(scene.doc) or {}
    head = [airspace.window_text(scene.doc)]
    if section.get("malformed"):
        head.append(f"{len(section['malformed'])} malformed zone(s) left out")
    head.append("no zone near the route" if not listed else "")
    # rows are placed in points down from the top, whatever height the layout gives the cell
    fig = ax.get_figure()
    assert fig is not None

    def at(down_pt: float) -> Any:
        return ax.transAxes + ScaledTranslation(0, -down_pt / 72, fig.dpi_scale_trans)

    def write(x: float, down: float, text: str, fontsize_pt: float = 6.5, **style: Any) -> None:
        t = ax.text(x, 1.0, text, fontsize=fontsize_pt, va="top", transform=at(down), linespacing=1.1, **style)
        t.set_in_layout(False)  # the cell is sized for its lines; a long one must not squeeze the views

    down = 0.0
    write(0.0, down, "; ".join(h for h in head if h), color="#444")
    down += ZONE_LINE_PT * 1.3
    for name, x, _ in ZONE_COLUMNS:
        write(x, down, name, fontweight="bold")
    down += ZONE_LINE_PT
    used = 3
    for shown, (z, cells) in enumerate(zip(listed, rows, strict=True)):
        height = max(len(c) for c in cells)
        if used + height > MAX_ZONE_LINES:
            write(ZONE_COLUMNS[0][1], down, f"... and {len(listed) - shown} more zone(s): the map lists them all")
            return
        status = str(z.get("status", ""))
        applies = status != airspace.NOT_APPLICABLE
        colour = airspace.colour(z.get("restriction"))
        # a filled square in the restriction's colour; an open one for a zone that does not apply then
        write(0.0, down, "\u25a0" if applies else "\u25a1", color=colour, fontsize_pt=8.0)
        weight = "bold" if status == "crossed" else "normal"
        for lines, (_, x, _) in zip(cells, ZONE_COLUMNS, strict=True):
            write(x, down, "\n".join(lines), fontweight=weight, color="#222" if applies else "#777")
        down += ZONE_LINE_PT * height + 1.5
        used += height


def _parts(geom: shapely.Geometry) -> list[Any]:
    return [p for p in getattr(geom, "geoms", [geom]) if p.geom_type == "Polygon"]


def _exteriors(geom: shapely.Geometry) -> list[FloatArray]:
    return [np.asarray(p.exterior.coords)[:, :2] for p in _parts(geom)]


def _outlines(geom: shapely.Geometry) -> list[FloatArray]:
    """Every ring or line of a geometry, as (N, 2) arrays (points as one-vertex arrays)."""
    out: list[FloatArray] = []
    for part in getattr(geom, "geoms", [geom]):
        if part.geom_type == "Polygon":
            out += [np.asarray(r.coords)[:, :2] for r in (part.exterior, *part.interiors)]
        elif part.geom_type in ("LineString", "LinearRing", "Point"):
            out.append(np.asarray(part.coords)[:, :2])
        else:
            out += _outlines(part)
    return out


def _nice(value: float) -> float:
    decade = 10.0 ** np.floor(np.log10(max(value, 1e-9)))
    return float(next(m * decade for m in (1, 2, 5, 10) if m * decade >= value * 0.7))
