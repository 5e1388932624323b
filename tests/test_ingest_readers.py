"""The MVNX and Motive CSV readers on the real exports in ../shared/realdata and on files made to vary them."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from stages.ingest.motive import read_motive_csv
from stages.ingest.mvnx import read_mvnx
from helpers.ingest_files import marker_columns, write_motive, write_mvnx

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"
REAL_MVNX = REALDATA / "mvnx" / "blender-mvnx-io_test_mocap.mvnx"
REAL_HMV = REALDATA / "optitrack" / "hmv-s16_sample_optitrack_take.csv"
REAL_EMPTY = REALDATA / "optitrack" / "ha5dzs_test_default.csv"


def _real(path: Path) -> Path:
    if not path.is_file():
        pytest.skip(f"real recordings not available ({path} is missing)")
    return path


# -- real MVNX -----------------------------------------------------------------

@pytest.fixture(scope="module")
def real_mvnx():
    return read_mvnx(_real(REAL_MVNX))


def test_real_mvnx_counts_rate_and_version(real_mvnx):
    rec = real_mvnx
    assert rec.mvnx_version == "4" and rec.mvn_version == "2019.0.0"
    assert rec.frame_rate == 60.0 and rec.configuration == "UpperBody"
    assert rec.n_frames == 112 and list(rec.frame_index[:3]) == [0, 1, 2] and rec.frame_index[-1] == 111
    assert len(rec.segments) == 23 and rec.segments[0] == "Pelvis" and rec.segments[-1] == "LeftToe"
    assert len(rec.joints) == 22 and rec.joints[0] == "jL5S1"
    assert len(rec.sensors) == 11 and rec.foot_contacts == ["LeftFoot_Heel", "LeftFoot_Toe", "RightFoot_Heel",
                                                            "RightFoot_Toe"]


def test_real_mvnx_time_from_index_not_the_jittery_time_attribute(real_mvnx):
    # the file's time attribute goes 0, 17, 33, 50 ms ...; index / frameRate is exact
    assert real_mvnx.time_s[1] == pytest.approx(1 / 60, abs=1e-12)
    assert real_mvnx.time_s[-1] == pytest.approx(111 / 60, abs=1e-12)
    assert np.allclose(np.diff(real_mvnx.time_s), 1 / 60)


def test_real_mvnx_known_values(real_mvnx):
    pos = real_mvnx.segment_stream("position")
    quat = real_mvnx.segment_stream("orientation")
    assert pos.shape == (112, 23, 3) and quat.shape == (112, 23, 4)
    assert pos[0, 0] == pytest.approx([0.0, 0.0, -0.000657])            # the pinned pelvis
    assert pos[0, 1] == pytest.approx([-0.033633, -0.000382, 0.109272])  # L5
    assert quat[0, 0] == pytest.approx([0.988107, 0.008481, -0.146731, -0.045195])
    assert real_mvnx.streams["jointAngle"][0, :3] == pytest.approx([-0.857073, -0.687262, 16.309278])
    assert np.all(real_mvnx.streams["footContacts"] == 1.0)              # constant in this export
    assert real_mvnx.streams["centerOfMass"].shape == (112, 3)
    assert real_mvnx.streams["jointAngleErgo"].shape == (112, 12)
    assert real_mvnx.segment_points["Pelvis"]["jL5S1"] == pytest.approx([-0.00022, 0.0, 0.11496])


def test_real_mvnx_calibration_frames_kept_apart(real_mvnx):
    assert sorted(real_mvnx.calibration_frames) == ["identity", "tpose", "tpose-isb"]
    tpose = real_mvnx.calibration_frames["tpose"]["position"]
    assert tpose[2] == pytest.approx(0.863902)  # pelvis height in the T-pose, not a recording frame
    assert np.all(real_mvnx.streams["position"][:, 2] < 0.01)


def test_real_mvnx_stream_subset():
    rec = read_mvnx(_real(REAL_MVNX), streams=("position",))
    assert list(rec.streams) == ["position"] and rec.n_frames == 112


# -- real Motive CSV -------------------------------------------------------------

@pytest.fixture(scope="module")
def real_take():
    return read_motive_csv(_real(REAL_HMV))


def test_real_motive_header_and_time(real_take):
    take = real_take
    assert take.format_version == "1.21" and take.frame_rate == 120.0 and take.length_unit == "Meters"
    assert take.n_frames == 250 and take.frame[-1] == 249
    assert take.time_s[-1] == pytest.approx(249 / 120)
    assert take.metadata["Take Name"] == "Take 2016-01-05 03.49.50 PM"


def test_real_motive_rigid_body_quaternion_reordered_to_wxyz(real_take):
    (body,) = real_take.rigid_bodies
    assert body.name == "Rigid Body 1" and body.type == "Rigid Body"
    assert body.quat_wxyz[0] == pytest.approx([-1.0, 0.000035, 0.000016, -0.000030])  # file: X,Y,Z,W
    assert body.xyz[0] == pytest.approx([0.060002, 0.019150, 0.076611])
    assert body.error_m[0] == pytest.approx(0.000004)
    assert body.valid.all()


def test_real_motive_markers_by_type_and_blank_columns(real_take):
    kinds = {m.key: m.type for m in real_take.markers}
    assert sum(t == "Rigid Body Marker" for t in kinds.values()) == 3
    assert sum(t == "Marker" for t in kinds.values()) == 9
    assert real_take.marker("Unlabeled:108").xyz[0] == pytest.approx([-0.724127, 0.716956, 2.824065])
    assert real_take.marker("Rigid Body 1_1").quality[0] == pytest.approx(0.998795)
    never = sorted(m.key for m in real_take.markers if not m.valid.any())
    assert never == ["Unlabeled:105", "Unlabeled:106", "Unlabeled:107"]  # blank in every frame
    assert all(m.valid.all() for m in real_take.markers if m.key not in never)


def test_real_motive_export_without_data_columns_is_empty():
    take = read_motive_csv(_real(REAL_EMPTY))
    assert take.format_version == "1.23" and take.frame_rate == 360.0 and take.length_unit == "Millimeters"
    assert take.n_frames == 1353 and take.markers == [] and take.rigid_bodies == []
    # the Time column is rounded to 1 ms (0.008); Frame / rate is not
    assert take.time_column_s[3] == pytest.approx(0.008)
    assert take.time_s[3] == pytest.approx(3 / 360)


# -- MVNX variants -----------------------------------------------------------------

@pytest.mark.parametrize("namespace,declaration,version", [(True, True, "4"), (False, False, "3"), (True, False, "3")])
def test_mvnx_namespace_declaration_and_version_variants(tmp_path, namespace, declaration, version):
    path = tmp_path / "v.mvnx"
    motion, _, _ = write_mvnx(path, n_frames=20, rate=240.0, namespace=namespace, declaration=declaration,
                              version=version)
    rec = read_mvnx(path)
    assert rec.mvnx_version == version and rec.n_frames == 20 and rec.frame_rate == 240.0
    pos, quat = motion.pose(np.arange(20) / 240.0)
    assert np.abs(rec.segment_stream("position") - pos).max() < 1e-6
    assert np.abs(rec.segment_stream("orientation") - quat).max() < 1e-6


def test_mvnx_unknown_elements_and_attributes_tolerated(tmp_path):
    path = tmp_path / "x.mvnx"
    write_mvnx(path, n_frames=5)
    text = path.read_text()
    text = text.replace("<comment></comment>", '<comment></comment><vendorBlock foo="1"><x>y</x></vendorBlock>', 1)
    text = text.replace('type="normal">', 'type="normal" vendorFlag="7"><markerLabel>LHand</markerLabel>'
                        '<customStream>1 2 3</customStream>')
    path.write_text(text)
    rec = read_mvnx(path)
    assert rec.n_frames == 5 and rec.ignored_elements == ["markerLabel"]
    assert rec.streams["customStream"].tolist() == [[1.0, 2.0, 3.0]] * 5


def test_mvnx_only_some_streams_and_late_first_index(tmp_path):
    path = tmp_path / "s.mvnx"
    write_mvnx(path, n_frames=8, rate=100.0, streams=("position",), first_index=250, calibration=False)
    rec = read_mvnx(path)
    assert list(rec.streams) == ["position"] and rec.calibration_frames == {}
    assert rec.time_s[0] == pytest.approx(2.5) and rec.segment_stream("orientation") is None


def test_mvnx_reading_is_streamed_with_bounded_memory(tmp_path):
    path = tmp_path / "big.mvnx"
    write_mvnx(path, n_frames=1500, streams=("orientation", "position", "velocity", "jointAngle"))
    size = path.stat().st_size

    def peak_of(streams):
        tracemalloc.start()
        rec = read_mvnx(path, streams=streams)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return rec, peak

    # a DOM holds every frame's text (ElementTree.parse peaks at ~1.6x this file); the pull parser holds one frame
    rec, peak = peak_of(())
    assert rec.n_frames == 1500 and size > 4e6
    assert peak < 0.1 * size, f"working memory {peak / 1e6:.2f} MB for a {size / 1e6:.1f} MB file"
    # what is kept costs its arrays (gathered in blocks, joined once at the end), not the XML
    rec, peak = peak_of(("position",))
    kept = rec.streams["position"].nbytes
    assert peak < 0.5e6 + 3 * kept, f"peak {peak / 1e6:.2f} MB for {kept / 1e6:.2f} MB of positions"


# -- Motive variants ---------------------------------------------------------------

@pytest.mark.parametrize("unit,scale", [("Meters", 1.0), ("Millimeters", 1000.0), ("Centimeters", 100.0)])
def test_motive_units_converted_to_metres(tmp_path, unit, scale):
    xyz = np.array([[0.1, 1.2, -0.3], [0.11, 1.25, -0.31]])
    path = tmp_path / "u.csv"
    write_motive(path, marker_columns(["M1"]), xyz * scale, unit=unit)
    assert read_motive_csv(path).marker("M1").xyz == pytest.approx(xyz, abs=1e-9)


@pytest.mark.parametrize("version", ["1.21", "1.22", "1.23", "1.24", "1.25"])
def test_motive_format_versions_and_timecode(tmp_path, version):
    rows = np.array([[1.0, 2.0, 3.0], [np.nan, np.nan, np.nan], [1.5, 2.5, 3.5]])
    path = tmp_path / "t.csv"
    write_motive(path, marker_columns(["Knee"]), rows, version=version, timecode=True, rate=100.0)
    take = read_motive_csv(path)
    assert take.format_version == version and take.timecode[2] == "00:00:00:02"
    assert take.marker("Knee").valid.tolist() == [True, False, True]
    assert take.marker("Knee").xyz[2] == pytest.approx([1.5e-3, 2.5e-3, 3.5e-3])


def test_motive_same_name_under_two_types_kept_apart(tmp_path):
    cols = marker_columns(["Hand"]) + marker_columns(["Hand"], kind="Rigid Body Marker")
    path = tmp_path / "d.csv"
    write_motive(path, cols, np.array([[1, 2, 3, 4, 5, 6.0]]), unit="Meters")
    take = read_motive_csv(path)
    assert sorted(m.key for m in take.markers) == ["Hand [Marker]", "Hand [Rigid Body Marker]"]
    assert take.marker("Hand [Rigid Body Marker]").xyz[0] == pytest.approx([4, 5, 6])


def test_motive_skipped_frame_numbers_keep_their_time(tmp_path):
    path = tmp_path / "f.csv"
    write_motive(path, marker_columns(["A"]), np.ones((3, 3)), frames=np.array([10, 11, 13]), rate=100.0)
    assert read_motive_csv(path).time_s.tolist() == pytest.approx([0.10, 0.11, 0.13])



# -- `mcplan ingest` on the real files ----------------------------------------------------

def test_cli_converts_each_real_file_on_its_own(tmp_path, capsys):
    from mcplan.artifacts import parquet_metadata
    from mcplan.cli import main
    import pyarrow.parquet as pq
    files = [_real(REAL_MVNX), _real(REAL_HMV), _real(REAL_EMPTY)]
    assert main(["ingest", *map(str, files), "--out", str(tmp_path)]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 3
    segments = pq.read_table(tmp_path / REAL_MVNX.stem / "xsens_segments.parquet").to_pandas()
    assert len(segments) == 112 and segments["time_s"].iloc[-1] == pytest.approx(111 / 60)
    assert segments[["L5_x", "L5_y", "L5_z"]].iloc[0].tolist() == pytest.approx([-0.033633, -0.000382, 0.109272])
    assert segments["contact_LeftFoot_Heel"].all()
    joints = pq.read_table(tmp_path / REAL_MVNX.stem / "xsens_joints.parquet").to_pandas()
    assert joints["jL5S1_z"].iloc[0] == pytest.approx(np.radians(16.309278))
    markers = pq.read_table(tmp_path / REAL_HMV.stem / "markers.parquet").to_pandas()
    # Motive's Y-up (x, y, z) becomes Z-up (x, -z, y)
    assert markers[["Unlabeled:108_x", "Unlabeled:108_y", "Unlabeled:108_z"]].iloc[0].tolist() == pytest.approx(
        [-0.724127, -2.824065, 0.716956])
    assert not markers["Unlabeled:105_valid"].any() and markers["Unlabeled:105_x"].isna().all()
    assert parquet_metadata(tmp_path / REAL_HMV.stem / "markers.parquet")["frame"] == "optitrack_zup_from_y"
    bodies = pq.read_table(tmp_path / REAL_HMV.stem / "rigid_bodies.parquet").to_pandas()
    # the body's identity orientation in Motive's world reads, in the Z-up frame, as the turn about x
    q = bodies[["Rigid Body 1_qw", "Rigid Body 1_qx", "Rigid Body 1_qy", "Rigid Body 1_qz"]].iloc[0].to_numpy()
    assert q == pytest.approx([np.sqrt(0.5), np.sqrt(0.5), 0.0, 0.0], abs=1e-4)
    empty = pq.read_table(tmp_path / REAL_EMPTY.stem / "markers.parquet")
    assert empty.num_rows == 1353 and empty.column_names == ["time_s", "optitrack_time_s", "frame"]
    # the same files give the same bytes
    digests = {p.relative_to(tmp_path): p.read_bytes() for p in sorted(tmp_path.rglob("*.*"))}
    assert main(["ingest", *map(str, files), "--out", str(tmp_path)]) == 0
    assert {p.relative_to(tmp_path): p.read_bytes() for p in sorted(tmp_path.rglob("*.*"))} == digests
