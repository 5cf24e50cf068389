"""Only the C extensions live here; everything else is in pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "geo._raycast", ["geo/_raycast.c"], extra_compile_args=["-O3", "-pthread"], extra_link_args=["-pthread"]
        ),
        Extension("geo._raster", ["geo/_raster.c"], extra_compile_args=["-O3"]),
        # no fused multiply-adds: the lattice must round as numpy does (tests compare bit for bit);
        # no trapping math (changes no value, lets the clamps and selects vectorise)
        Extension(
            "geo.terrain._terrain",
            ["geo/terrain/_terrain.c"],
            extra_compile_args=["-O3", "-ffp-contract=off", "-fno-trapping-math"],
        ),
        Extension("missionplan.planners._astar", ["missionplan/planners/_astar.c"], extra_compile_args=["-O3"]),
    ]
)
