"""The altitude profile as a small inline SVG for the HTML page (the sheet draws its own with matplotlib)."""

from __future__ import annotations

import html

import numpy as np

from missionplan.views.scene import FloatArray, Profile

WIDTH, HEIGHT = 1000.0, 150.0
PAD_L, PAD_R, PAD_T, PAD_B = 46.0, 12.0, 20.0, 24.0  # the titles sit above PAD_T
MAX_COLUMNS = 1500  # the obstacle outline is binned to this many columns (by maximum) on long routes


def profile_svg(profile: Profile, stops: list[int], min_alt: float, max_alt: float) -> str:
    s, tallest = _binned(profile.s, profile.tallest)
    length = max(float(profile.s[-1]), 1.0)
    top = max(float(profile.route_alt.max()), float(tallest.max(initial=0.0)), min_alt) * 1.2 + 2.0
    show_ceiling = max_alt <= top * 1.5
    top = max(top, max_alt * 1.05) if show_ceiling else top

    def x(v: FloatArray | float) -> FloatArray:
        return np.asarray(PAD_L + (WIDTH - PAD_L - PAD_R) * np.asarray(v, float) / length)

    def y(v: FloatArray | float) -> FloatArray:
        return np.asarray(HEIGHT - PAD_B - (HEIGHT - PAD_B - PAD_T) * np.asarray(v, float) / top)

    ground = float(y(0.0))
    # the obstacle outline as steps: each sample's top holds until the next sample
    sx = np.repeat(x(s), 2)[1:]
    sy = np.repeat(y(tallest), 2)[:-1]
    obstacles = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(sx, sy, strict=True))
    obstacles = f"{float(x(0.0)):.1f},{ground:.1f} {obstacles} {float(x(s[-1])):.1f},{ground:.1f}"
    wx, wy = x(profile.waypoint_s), y(profile.waypoint_alt)
    route_pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(wx, wy, strict=True))
    parts = [
        f'<svg id="mp-profile" viewBox="0 0 {WIDTH:g} {HEIGHT:g}" preserveAspectRatio="none" role="img" '
        'aria-label="altitude profile along the route" xmlns="http://www.w3.org/2000/svg">',
        f'<polygon id="mp-profile-obstacles" points="{obstacles}"/>',
    ]
    if np.any(profile.ground != 0):  # the plan's DEM: the ground line under the buildings
        gs, gz = _binned(profile.s, profile.ground)
        line = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(x(gs), y(np.maximum(gz, 0.0)), strict=True))
        parts.append(f'<polyline id="mp-profile-ground" points="{line}" fill="none" stroke="#8a6a3a"/>')
    parts += [_hline("mp-profile-min-alt", y(min_alt), f"min {min_alt:g} m")]
    if show_ceiling:
        parts.append(_hline("mp-profile-max-alt", y(max_alt), f"max {max_alt:g} m"))
    else:
        parts.append(
            f'<text class="mp-axis" x="{WIDTH - PAD_R:g}" y="13" text-anchor="end">'
            f"ceiling {max_alt:g} m above the frame</text>"
        )
    for k in stops:
        if 0 < k < len(wx) - 1:
            parts.append(f'<line class="mp-stop" x1="{wx[k]:.1f}" x2="{wx[k]:.1f}" y1="{PAD_T:g}" y2="{ground:.1f}"/>')
    parts.append(f'<polyline id="mp-profile-route" points="{route_pts}"/>')
    parts += [f'<circle class="mp-profile-wp" cx="{a:.1f}" cy="{b:.1f}" r="2.5"/>' for a, b in zip(wx, wy, strict=True)]
    parts += _axes(length, top, ground)
    parts.append("</svg>")
    return "\n".join(parts)


def _binned(s: FloatArray, tallest: FloatArray) -> tuple[FloatArray, FloatArray]:
    if len(s) <= MAX_COLUMNS:
        return s, tallest
    edges = np.linspace(0, len(s), MAX_COLUMNS + 1).astype(int)
    return s[edges[:-1]], np.maximum.reduceat(tallest, edges[:-1])


def _hline(ident: str, at: FloatArray, label: str) -> str:
    return (
        f'<line id="{ident}" class="mp-limit" x1="{PAD_L:g}" x2="{WIDTH - PAD_R:g}" y1="{float(at):.1f}" '
        f'y2="{float(at):.1f}"/><text class="mp-axis" x="{WIDTH - PAD_R:g}" y="{float(at) - 3:.1f}" '
        f'text-anchor="end">{html.escape(label)}</text>'
    )


def _axes(length: float, top: float, ground: float) -> list[str]:
    out = [f'<line class="mp-axis-line" x1="{PAD_L:g}" x2="{WIDTH - PAD_R:g}" y1="{ground:.1f}" y2="{ground:.1f}"/>']
    for v in _ticks(length):
        px = PAD_L + (WIDTH - PAD_L - PAD_R) * v / length
        out.append(f'<text class="mp-axis" x="{px:.1f}" y="{HEIGHT - 8:g}" text-anchor="middle">{v:g} m</text>')
    for v in _ticks(top, 4):
        py = HEIGHT - PAD_B - (HEIGHT - PAD_B - PAD_T) * v / top
        out.append(f'<text class="mp-axis" x="{PAD_L - 4:g}" y="{py + 3:.1f}" text-anchor="end">{v:g} m</text>')
    out.append(
        f'<text class="mp-axis mp-axis-title" x="{PAD_L:g}" y="13">altitude above home; '
        "grey: the tallest building top within the clearance band</text>"
    )
    return out


def _ticks(span: float, count: int = 8) -> list[float]:
    raw = span / count
    decade = 10.0 ** np.floor(np.log10(raw))
    step = next(m * decade for m in (1, 2, 5, 10) if m * decade >= raw)
    return [float(v) for v in np.arange(0.0, span + 1e-9, step)]
