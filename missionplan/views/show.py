"""``missionplan show RESULT.json --city CITY -o FILE``: render a saved plan again, without planning.

    missionplan show plan.json --city city.geojson -o map.html -o sheet.pdf [--map-tiles URL]

The output's suffix picks the view: .html the interactive map, .png/.svg/.pdf the mission sheet.
A ``missionplan batch`` --out directory instead of RESULT.json renders the batch's map (.html):
every mission with a time slider (``views.batch_map``).
Errors are one line and exit 2: a missing or unreadable JSON, an error document, a city
that is not the one the plan was made over, an output that cannot be written.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from geo.city import City
from missionplan.errors import ExitCode
from missionplan.views.scene import ViewError, check_city_matches, check_document, read_plan_city

VIEW_SUFFIXES = (".html", ".htm", ".png", ".svg", ".pdf")


def show_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="missionplan show",
        description="Render a saved plan (a --json result) as an offline map (.html) or a mission sheet "
        "(.png, .svg, .pdf), without planning again.",
    )
    p.add_argument(
        "result",
        metavar="RESULT.json",
        help="the plan, as written by missionplan --json; or a missionplan batch --out directory (its map, .html)",
    )
    p.add_argument(
        "--city", "--geojson", dest="city", required=True, metavar="FILE", help="the city the plan was made over"
    )
    p.add_argument(
        "-o",
        "--output",
        required=True,
        action="append",
        metavar="FILE",
        help="FILE.html, FILE.png, FILE.svg or FILE.pdf; repeat for several",
    )
    p.add_argument("--map-tiles", metavar="URL", help="base map tiles for the HTML, e.g. https://HOST/{z}/{x}/{y}.png")
    p.add_argument("--map-tiles-attribution", metavar="TEXT", help="the tiles' attribution (their licence asks)")
    p.add_argument("--quiet", action="store_true", help="print nothing but errors")
    return p


def show_main(argv: Sequence[str] | None = None) -> int:
    args = show_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        if Path(args.result).is_dir():  # a batch's --out: all its missions on one map with a time slider
            from missionplan.views.batch_map import write_batch_map

            for out in args.output:
                if Path(out).suffix.lower() not in (".html", ".htm"):
                    raise ViewError(f"{out}: a batch's map is HTML: write it as .html")
                written = write_batch_map(
                    args.result,
                    out,
                    args.city,
                    tiles_url=args.map_tiles,
                    tiles_attribution=args.map_tiles_attribution,
                )
                if not args.quiet:
                    print(f"wrote {written}", file=sys.stderr)
            return ExitCode.OK
        doc = read_document(args.result)
        city = load_plan_city(doc, args.city)
        for out in args.output:
            written = render_view(
                doc, city, out, tiles_url=args.map_tiles, tiles_attribution=args.map_tiles_attribution
            )
            if not args.quiet:
                print(f"wrote {written}", file=sys.stderr)
    except ViewError as exc:
        print(f"missionplan: error: {exc}", file=sys.stderr)
        return exc.exit_code
    return ExitCode.OK


def render_view(
    doc: Mapping[str, Any],
    city: City,
    path: str | os.PathLike[str],
    *,
    tiles_url: str | None = None,
    tiles_attribution: str | None = None,
) -> Path:
    """Write the view the suffix asks for: the map (.html) or the sheet (.png, .svg, .pdf)."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIEW_SUFFIXES:
        raise ViewError(f"{path}: write a map as .html or a mission sheet as .png, .svg or .pdf")
    if suffix in (".html", ".htm"):
        from missionplan.views.html_map import render_html

        return render_html(doc, city, path, tiles_url, tiles_attribution=tiles_attribution)
    from missionplan.views.sheet import render_sheet

    return render_sheet(doc, city, path)


def read_document(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A plan document from a file, or a ViewError that says what is wrong with it."""
    try:
        text = Path(path).read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise ViewError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ViewError(f"{path} is not UTF-8 text, not a --json result") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ViewError(f"{path} is not valid JSON: {exc.msg} at line {exc.lineno}, column {exc.colno}") from None
    try:
        check_document(doc)
    except ViewError as exc:
        raise ViewError(f"{path}: {exc}") from None
    return dict(doc)


def load_plan_city(doc: Mapping[str, Any], path: str | os.PathLike[str]) -> City:
    """The city file, read as the plan read it (``scene.read_plan_city``), checked to be the plan's city."""
    city = read_plan_city(doc, path)
    check_city_matches(doc, city)
    return city
