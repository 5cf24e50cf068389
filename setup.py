"""Only the C extensions live here; everything else is in pyproject.toml."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension("geo._raycast", ["geo/_raycast.c"], extra_compile_args=["-O3"]),
        Extension("geo._raster", ["geo/_raster.c"], extra_compile_args=["-O3"]),
        Extension("missionplan.planners._astar", ["missionplan/planners/_astar.c"], extra_compile_args=["-O3"]),
    ]
)
