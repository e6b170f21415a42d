"""DAQ logs and ATI calibrations: parsing, units, and one-line errors naming the file and line."""

from __future__ import annotations

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.daq import (find_calibration, header_rate, read_calibration, read_daq_log, scale_matrix,
                                  volts_to_wrench)
from hhi_ml.sim.raw_files import calibration_matrix, volts_for, write_cal

LOG = ("# LabVIEW DAQ log\n# Sample rate: 100 Hz\n# Time (s)\tai0\tai1\tai2\tai3\tai4\tai5\n"
       "512.001\t0.1\t0.2\t0.3\t0.4\t0.5\t0.6\n"
       "512.012\t0.1\t0.2\t0.3\t0.4\t0.5\t0.6\n"
       "\n"
       "512.020\t-0.1\t-0.2\t-0.3\t-0.4\t-0.5\t-0.6\n")


def test_tab_log_with_host_stamps_made_relative(tmp_path):
    path = tmp_path / "P01_block1"  # the study saved its logs without an extension
    path.write_text(LOG)
    log = read_daq_log(path)
    np.testing.assert_allclose(log.time, [0.0, 0.011, 0.019], atol=1e-9)
    np.testing.assert_allclose(log.volts[2], [-0.1, -0.2, -0.3, -0.4, -0.5, -0.6])
    assert log.lines.tolist() == [4, 5, 7]
    assert header_rate(log.header) == 100.0


def test_comma_log_without_time_column(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("# no time column\n" + "\n".join(",".join(["0.5"] * 6) for _ in range(4)) + "\n")
    log = read_daq_log(path)
    assert log.time is None and log.volts.shape == (4, 6)
    assert header_rate(log.header) is None


@pytest.mark.parametrize("text, expected", [
    (LOG.replace("\t", ";"), r"line 4: .*expected 7 tab- or comma-separated numbers"),
    (LOG.replace("512.012\t0.1", "512.012\tnan?"), r"line 5: 'nan\?' is not a number"),
    (LOG.replace("512.020", "511.000"), r"line 7: time 511 s goes back from 512.012 s"),
    (LOG.replace("512.012\t0.1\t0.2", "512.012\t0.1"), r"line 5: 6 columns; expected 7 like line 4"),
    (LOG + "# a late comment\n", r"line 8: a '#' comment after the data began"),
    ("# only a header\n", r"no samples"),
    (LOG.replace("0.1\t0.2\t0.3\t0.4\t0.5\t0.6\n512.012", "0.1\t0.2\t0.3\n512.012"), r"line 4: 4 columns; expected 7"),
])
def test_bad_logs_are_one_line_naming_file_and_line(tmp_path, text, expected):
    path = tmp_path / "P01_block1.txt"
    path.write_text(text)
    with pytest.raises(HhiError, match=expected) as info:
        read_daq_log(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_binary_file_is_refused(tmp_path):
    path = tmp_path / "P01_block1.tdms"
    path.write_bytes(bytes(range(256)) * 4)
    with pytest.raises(HhiError, match="not a text file"):
        read_daq_log(path)


def test_cal_file_round_trip_turns_volts_into_the_wrench(tmp_path):
    rng = np.random.default_rng(3)
    matrix = calibration_matrix(rng)
    write_cal(tmp_path / "FT12345.cal", "FT12345", matrix)
    read, notes = read_calibration(tmp_path / "FT12345.cal")
    np.testing.assert_allclose(read, matrix, atol=1e-12)
    assert "FT12345" in notes[-1] and "N/N-m" in notes[-1]
    wrench = np.array([[10.0, -5.0, 30.0, 0.5, -0.2, 0.1], [0, 0, 0, 0, 0, 0]])
    back = volts_to_wrench(volts_for(wrench, matrix), read)
    # the DAQ's 16-bit volts are the only loss: well inside the sensor's 1/16 N, 1/752 N·m
    assert np.all(np.abs(back - wrench)[:, :3] < 0.02) and np.all(np.abs(back - wrench)[:, 3:] < 0.001)
    assert find_calibration(tmp_path, None) == tmp_path / "FT12345.cal"


def test_cal_units_and_the_axis_rows_fallback(tmp_path):
    rows = "".join(f'<Axis Name="{a}" values="{" ".join("2" if i == j else "0" for j in range(6))}" scale="4"/>'
                   for i, a in enumerate(["Fx", "Fy", "Fz", "Tx", "Ty", "Tz"]))
    (tmp_path / "old.cal").write_text(f'<FTSensor Serial="FT1"><Calibration ForceUnits="lbf" TorqueUnits="N-mm">'
                                      f'{rows}</Calibration></FTSensor>')
    matrix, notes = read_calibration(tmp_path / "old.cal")
    np.testing.assert_allclose(np.diag(matrix), [0.5 * 4.4482216152605] * 3 + [0.5e-3] * 3)
    assert "no UserAxis rows" in notes[0]


@pytest.mark.parametrize("text, expected", [
    ("<FTSensor><Calibration ForceUnits='N'>", r"not an ATI calibration file"),
    ("<FTSensor><Other/></FTSensor>", r"no <Calibration> element"),
    ("<Calibration ForceUnits='stone'></Calibration>", r"unit 'stone' not known"),
    ("<Calibration><UserAxis Name='Fx' values='1 2 3 4 5 6'/></Calibration>", r'no <UserAxis Name="Fy">'),
])
def test_bad_cal_files(tmp_path, text, expected):
    (tmp_path / "x.cal").write_text(text)
    with pytest.raises(HhiError, match=expected):
        read_calibration(tmp_path / "x.cal")


def test_scale_factors_and_calibration_discovery(tmp_path):
    np.testing.assert_allclose(np.diag(scale_matrix([1, 2, 3, 4, 5, 6], "importer.scale")), [1, 2, 3, 4, 5, 6])
    by_name = scale_matrix({"Fx": 1, "Fy": 1, "Fz": 2, "Tx": 0.1, "Ty": 0.1, "Tz": 0.1}, "importer.scale")
    assert by_name[2, 2] == 2
    for bad in ([1, 2, 3], [1, 2, 3, 4, 5, 0], "five", {"Fx": 1}):
        with pytest.raises(HhiError, match="importer.scale"):
            scale_matrix(bad, "importer.scale")
    assert find_calibration(tmp_path, None) is None
    (tmp_path / "a.cal").write_text("x"), (tmp_path / "b.cal").write_text("y")
    with pytest.raises(HhiError, match=r"2 .cal files \(a.cal, b.cal\); expected one"):
        find_calibration(tmp_path, None)
    assert find_calibration(tmp_path, "b.cal") == tmp_path / "b.cal"
    with pytest.raises(HhiError, match="calibration file not found"):
        find_calibration(tmp_path, "c.cal")
