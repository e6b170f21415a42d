"""Units in headers: converted to SI where known, refused naming the column where not; sample rates
read with their unit, from the line that names the sample rate (issue 19, item 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.daq import header_rate, read_daq_log
from hhi_ml.importers.motive import read_motive_csv
from hhi_ml.importers.text import parse_text
from hhi_ml.importers.thesis import NAMES as THESIS_NAMES
from hhi_ml.importers.wrench_pose_csv import READER

LBF = 4.4482216152605  # N


def _pair(folder, wrench_header, pose_header, rows=4):
    folder.mkdir()
    (folder / "w.csv").write_text(wrench_header + "\n" + "\n".join("1,2,3,1000,-500,250" for _ in range(rows)) + "\n")
    (folder / "p.csv").write_text(pose_header + "\n" + "\n".join(f"{1000 + k},-20,3,0,0,0,1" for k in range(rows)) + "\n")
    return READER.read(folder, {"wrench_file": "w.csv", "pose_file": "p.csv", "rate_hz": 100, "up_axis": "z"})


def test_lbf_n_mm_and_mm_columns_are_converted_to_n_n_m_and_m(tmp_path):
    [block] = _pair(tmp_path / "rec", "Fx (lbf),Fy (N),Fz [lbf],Tx (N·mm),Ty (Nmm),Tz (N-mm)",
                    "x (mm),y (mm),z (cm),qx,qy,qz,qw")
    np.testing.assert_allclose(block.wrench[0], [LBF, 2.0, 3 * LBF, 1.0, -0.5, 0.25])
    np.testing.assert_allclose(block.position[0], [1.0, -0.02, 0.03])
    assert any("converted to SI: Fx from lbf, Fz from lbf, Tx from N·mm" in n for n in block.notes)


def test_ms_and_deg_columns_of_a_thesis_file_are_converted_to_s_and_rad(tmp_path):
    path = tmp_path / "Part1_Block1_Trial1_robot.txt"
    path.write_text("time [ms]\tX (m)\tY (mm)\ttheta (deg)\tomega (deg/s)\tv (cm/s)\tFx (N)\n"
                    + "".join(f"{10 * k}\t{0.01 * k}\t{k}\t90\t180\t50\t1\n" for k in range(3)))
    table = parse_text(path, THESIS_NAMES, required=("time", "X", "Y"))
    np.testing.assert_allclose(table.columns["time"], [0.0, 0.01, 0.02])
    np.testing.assert_allclose(table.columns["Y"], [0.0, 0.001, 0.002])
    np.testing.assert_allclose(table.columns["theta"], math.pi / 2)
    np.testing.assert_allclose(table.columns["omega"], math.pi)
    np.testing.assert_allclose(table.columns["v"], 0.5)
    np.testing.assert_allclose(table.columns["X"], [0.0, 0.01, 0.02])  # SI stays as it is


@pytest.mark.parametrize("header, column, unit", [
    ("Fx (kgf),Fy,Fz,Tx,Ty,Tz", "Fx (kgf)", "kgf"),
    ("Fx,Fy,Fz,Tx (lbf·in),Ty,Tz", "Tx (lbf·in)", "lbf·in"),
])
def test_an_unknown_unit_is_refused_in_one_line_naming_the_column(tmp_path, header, column, unit):
    with pytest.raises(HhiError) as info:
        _pair(tmp_path / "rec", header, "x,y,z,qx,qy,qz,qw")
    message = str(info.value)
    assert f"column {column!r}: unit {unit} not known" in message and "\n" not in message
    assert "w.csv" in message and "expected N" in message


def test_a_unit_on_a_quaternion_column_is_refused(tmp_path):
    with pytest.raises(HhiError, match=r"p\.csv: line 1 column 'qw \(deg\)': unit deg not known"):
        _pair(tmp_path / "rec", "Fx,Fy,Fz,Tx,Ty,Tz", "x,y,z,qx,qy,qz,qw (deg)")


@pytest.mark.parametrize("lines, rate", [
    (["Sample rate: 1 kHz"], 1000.0),
    (["Sampling rate = 2.5 kHz"], 2500.0),
    (["Scan rate: 500 S/s"], 500.0),
    (["Rate (Hz): 250"], 250.0),
    (["Sample rate: 100 Hz"], 100.0),
    (["Sample rate: 100"], 100.0),  # no unit: Hz
])
def test_sample_rates_are_read_with_their_unit(lines, rate):
    assert header_rate(lines) == rate


def test_a_baud_rate_line_is_not_the_sample_rate():
    assert header_rate(["LabVIEW DAQ log", "Baud rate: 115200"]) is None
    assert header_rate(["Baud rate: 115200", "Frame rate of the camera: 30", "Sample rate: 1 kHz"]) == 1000.0


def test_a_sample_rate_in_an_unknown_unit_or_stated_twice_is_refused():
    with pytest.raises(HhiError, match=r"header line 'Sample rate: 60 rpm': sample rate unit 'rpm' not known"):
        header_rate(["Sample rate: 60 rpm"])
    with pytest.raises(HhiError, match=r"two sample rates, 100 and 1000 Hz"):
        header_rate(["Sample rate: 100 Hz", "Sampling rate: 1 kHz"])


def test_a_daq_log_with_millisecond_stamps_and_millivolts_is_read_in_s_and_v(tmp_path):
    path = tmp_path / "P01_block1"
    path.write_text("# LabVIEW DAQ log\n# Sample rate: 1 kHz\n# Time (ms)\tai0 (mV)\tai1\tai2\tai3\tai4\tai5 (V)\n"
                    + "".join(f"{512000 + k}\t{100 * k}\t0.2\t0.3\t0.4\t0.5\t0.6\n" for k in range(4)))
    log = read_daq_log(path)
    np.testing.assert_allclose(log.time, [0.0, 0.001, 0.002, 0.003], atol=1e-9)
    np.testing.assert_allclose(log.volts[:, 0], [0.0, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(log.volts[:, 5], 0.6)
    assert header_rate(log.header) == 1000.0


def test_a_daq_log_column_in_an_unknown_unit_is_refused_naming_it(tmp_path):
    path = tmp_path / "P01_block1"
    path.write_text("# Time (s)\tai0 (N)\tai1\tai2\tai3\tai4\tai5\n" + "0.0\t1\t1\t1\t1\t1\t1\n0.01\t1\t1\t1\t1\t1\t1\n")
    with pytest.raises(HhiError, match=r"P01_block1: header column 'ai0 \(N\)': unit N not known for a voltage"):
        read_daq_log(path)


MOTIVE = ("Format Version,1.23,Take Name,P01_block1,Export Frame Rate,100.000000,Rotation Type,Quaternion,"
          "Length Units,Meters,Coordinate Space,Global\n\n,Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,"
          "Rigid Body,Rigid Body,Rigid Body\n,Name,handle,handle,handle,handle,handle,handle,handle\n"
          ",,Rotation,Rotation,Rotation,Rotation,Position,Position,Position\nFrame,{time},X,Y,Z,W,X,Y,Z\n")


def test_a_motive_time_column_in_milliseconds_is_read_in_seconds(tmp_path):
    path = tmp_path / "P01_block1.csv"
    path.write_text(MOTIVE.format(time="Time (ms)") + "".join(f"{k},{10 * k},0,0,0,1,0,1,0\n" for k in range(3)))
    take = read_motive_csv(path, [None])
    np.testing.assert_allclose(take.time, [0.0, 0.01, 0.02])
    path.write_text(MOTIVE.format(time="Time (Frames)") + "0,0,0,0,0,1,0,1,0\n")
    with pytest.raises(HhiError, match=r"line 6 column 'Time \(Frames\)': unit Frames not known for a time column"):
        read_motive_csv(path, [None])
