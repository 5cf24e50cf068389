"""Against real ArduPilot / PX4 SITL binaries, when the environment names one (else skipped, saying why).

The launcher's own behaviour (how it starts PX4, what its errors say) is tested here too, with a
stand-in ``px4`` script laid out as a PX4 build is: those tests always run.
"""

from __future__ import annotations

import json
import stat
from collections.abc import Iterator
from pathlib import Path

import pytest

import missionplan
import missionplan.cli
from missionplan.mission import build_mission
from missionplan.vehicle.upload import open_session, upload_mission
from sitl.launch import (
    ARDUPILOT_ENV,
    PX4_ENV,
    PX4_ROOTFS_ENV,
    RunningSitl,
    SitlError,
    binary_from_env,
    start_ardupilot,
    start_px4,
)

KINDS = [("ardupilot", ARDUPILOT_ENV), ("px4", PX4_ENV)]
# the matrix: eight uploads in a row to one vehicle, with mixed options
MATRIX = [
    [],
    ["--acceptance-radius", "2.5"],
    ["--end", "rtl-direct", "--force"],
    [],
    ["--speed", "9"],
    ["--end", "home"],
    ["--acceptance-radius", "2.5"],
    ["--backend", "mavsdk", "--speed", "8"],
]


@pytest.fixture(params=KINDS, ids=[k for k, _ in KINDS])
def real_sitl(request: pytest.FixtureRequest, example_city: Path) -> Iterator[RunningSitl]:
    kind, env = request.param
    binary = binary_from_env(kind)
    if binary is None:
        pytest.skip(f"no {kind} SITL binary: set {env} to its path to run this test")
    result = missionplan.plan(example_city)
    home = (result.frame.lat0, result.frame.lon0, 400.0)
    start = start_ardupilot if kind == "ardupilot" else start_px4
    with start(binary, home) as sitl:
        yield sitl


def test_upload_and_verify_on_a_real_sitl(real_sitl: RunningSitl, example_city: Path) -> None:
    result = missionplan.plan(example_city)
    session = open_session(real_sitl.url, connect_timeout=30)
    try:
        report = upload_mission(session, build_mission(result.waypoints_lla), home_alt_amsl=400.0)
    finally:
        session.close()
    assert report.verified, report.mismatches


def test_eight_consecutive_uploads_with_mixed_options_all_verify(
    real_sitl: RunningSitl, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The issue: every upload option holds on a real autopilot, upload after upload."""
    outcomes = []
    for n, options in enumerate(MATRIX, start=1):
        argv = ["--geojson", str(example_city), "--upload", real_sitl.url, "--connect-timeout", "30", "--json", "-",
                *options]  # fmt: skip
        code = missionplan.cli.main(argv)
        out, err = capsys.readouterr()
        doc = json.loads(out) if out.strip().startswith("{") else {}
        verified = bool(doc.get("upload", {}).get("verified"))
        outcomes.append((n, " ".join(options) or "plain", code, verified, err.strip()[-400:]))
    failed = [o for o in outcomes if o[2] != 0 or not o[3]]
    assert not failed, "\n".join(f"upload {n} ({opts}): exit {code}, verified {v}: {err}" for n, opts, code, v, err
                                 in failed)  # fmt: skip


def test_corridor_fence_round_trip_on_a_real_sitl(
    real_sitl: RunningSitl, example_city: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The plugin issue: the corridor fence uploads and reads back equal on the real autopilot."""
    argv = ["--geojson", str(example_city), "--upload", real_sitl.url, "--connect-timeout", "30", "--json", "-",
            "--fence", "corridor"]  # fmt: skip
    code = missionplan.cli.main(argv)
    out, err = capsys.readouterr()
    doc = json.loads(out)
    assert code == 0, err[-400:]
    assert doc["upload"]["verified"] and doc["fence_upload"]["verified"], doc.get("fence_upload")
    assert doc["fence_upload"]["items_sent"] == len(doc["fence"]["polygon"])


def test_a_hilly_plan_uploads_in_both_altitude_frames_on_a_real_sitl(
    real_sitl: RunningSitl, example_city: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The terrain issue: a plan over a DEM (a 10 % slope through the SITL's 400 m home) uploads
    and reads back in the relative and the amsl frame; amsl altitudes follow the vehicle's home."""
    import numpy as np
    import rasterio
    from pyproj import Transformer
    from rasterio.transform import from_origin

    frame = missionplan.plan(example_city).frame
    x0, y0 = Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True).transform(frame.lon0, frame.lat0)
    cols, _ = np.meshgrid(np.arange(100), np.arange(100))
    z = (400.0 + 0.1 * ((x0 - 500 + (cols + 0.5) * 10) - x0)).astype(np.float32)
    dem = tmp_path / "slope.tif"
    with rasterio.open(dem, "w", driver="GTiff", width=100, height=100, count=1, dtype="float32", crs="EPSG:32632",
                       transform=from_origin(x0 - 500, y0 + 500, 10, 10)) as out:  # fmt: skip
        out.write(z, 1)
    for frame_option in ("relative", "amsl"):
        argv = ["--geojson", str(example_city), "--dem", str(dem), "--alt-frame", frame_option, "--upload",
                real_sitl.url, "--connect-timeout", "30", "--json", "-"]  # fmt: skip
        code = missionplan.cli.main(argv)
        out, err = capsys.readouterr()
        doc = json.loads(out)
        assert code == 0 and doc["upload"]["verified"], err[-400:]
        assert doc["frame"]["ground"].startswith("ground from")


# ---- the launcher, with a stand-in binary ------------------------------------------------

FAKE_PX4 = """#!/bin/sh
# a stand-in for PX4's SITL binary: checks its ROMFS argument as px4 does, then exits
for arg; do last=$arg; done
if [ ! -f "$last/init.d-posix/rcS" ]; then
    echo "INFO  [px4] startup script: /bin/sh etc/init.d-posix/rcS 0"
    echo "ERROR [px4] Error opening startup file, does not exist: etc/init.d-posix/rcS"
    exit 255
fi
echo "INFO  [px4] args: $*"
echo "ERROR [px4] no simulator in this test"
exit 3
"""


def px4_build(root: Path, with_romfs: bool = True) -> Path:
    """A PX4 build's layout: build/px4_sitl_default/{bin/px4, etc/init.d-posix/rcS}."""
    build = root / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    binary = build / "bin" / "px4"
    binary.write_text(FAKE_PX4)
    binary.chmod(binary.stat().st_mode | stat.S_IXUSR)
    if with_romfs:
        (build / "etc" / "init.d-posix").mkdir(parents=True)
        (build / "etc" / "init.d-posix" / "rcS").write_text("# rcS\n")
    return binary


def test_px4_is_given_its_romfs_directory_and_errors_say_what_ran_and_what_it_printed(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv(PX4_ROOTFS_ENV, raising=False)
    binary = px4_build(tmp_path)
    with pytest.raises(SitlError) as failure:
        start_px4(str(binary), (47.0, 8.0, 400.0))
    message = str(failure.value)
    romfs = str(binary.resolve().parent.parent / "etc")
    assert "exited with code 3" in message, "the ROMFS check passed: it got build/px4_sitl_default/etc"
    assert f"-d {romfs}" in message and str(binary) in message, "the error says what was run"
    assert message.rstrip().endswith("no simulator in this test"), "and ends with what it printed"
    assert f"args: -i 0 -d {romfs}" in message


def test_px4_romfs_missing_is_said_before_starting(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(PX4_ROOTFS_ENV, raising=False)
    binary = px4_build(tmp_path, with_romfs=False)
    with pytest.raises(SitlError, match=f"PX4 ROMFS not found.*{PX4_ROOTFS_ENV}"):
        start_px4(str(binary), (47.0, 8.0, 400.0))
    monkeypatch.setenv(PX4_ROOTFS_ENV, str(tmp_path / "elsewhere"))
    with pytest.raises(SitlError, match="elsewhere"):
        start_px4(str(binary), (47.0, 8.0, 400.0))


def test_the_old_argument_gets_px4s_complaint_into_the_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Given the build directory (the old launcher's argument), PX4 exits 255: the error quotes it."""
    binary = px4_build(tmp_path)
    monkeypatch.setattr("sitl.launch.px4_rootfs", lambda _binary: binary.parent.parent)
    with pytest.raises(SitlError) as failure:
        start_px4(str(binary), (47.0, 8.0, 400.0))
    assert "exited with code 255" in str(failure.value)
    assert "Error opening startup file, does not exist: etc/init.d-posix/rcS" in str(failure.value)


def test_binary_from_env_names_only_existing_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(PX4_ENV, str(tmp_path / "missing"))
    assert binary_from_env("px4") is None
    real = tmp_path / "px4"
    real.write_text("")
    monkeypatch.setenv(PX4_ENV, str(real))
    assert binary_from_env("px4") == str(real)
