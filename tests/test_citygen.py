import shapely

from geo import LocalFrame, load_city
from missionplan.study.citygen import CitySpec, generate_city


def test_same_seed_same_city_other_seed_other_city() -> None:
    spec = CitySpec(width_m=300, height_m=300, seed=11)
    assert generate_city(spec) == generate_city(spec)
    assert generate_city(spec) != generate_city(CitySpec(width_m=300, height_m=300, seed=12))


def test_coverage_and_heights_follow_the_spec() -> None:
    for coverage in (0.1, 0.35, 0.6):
        spec = CitySpec(
            width_m=800, height_m=800, coverage=coverage, min_height_m=10, max_height_m=120, seed=3, mixed_tags=False
        )
        city = load_city(generate_city(spec))
        assert not city.report.rejected and not city.report.repaired
        footprints = city.buildings.projected(LocalFrame(*spec.origin)).footprints
        achieved = shapely.area(footprints).sum() / (800 * 800)
        assert abs(achieved - coverage) < 0.05 * max(coverage, 0.2), (coverage, achieved)
        assert city.buildings.tops.min() >= 10 and city.buildings.tops.max() <= 120
        assert (city.buildings.tops > 0.6 * 120).any(), "a few towers"
        assert not shapely.intersects(shapely.union_all(footprints[:1]), shapely.union_all(footprints[1:]))


def test_mixed_tags_read_like_real_files() -> None:
    city = load_city(generate_city(CitySpec(seed=5)))
    assert set(city.report.height_sources) == {"height", "levels"}
    heights = [f["properties"].get("height") for f in generate_city(CitySpec(seed=5))["features"]]
    assert any(isinstance(h, str) and h.endswith(" m") for h in heights)
    assert any(isinstance(h, str) and h.endswith("'") for h in heights)
