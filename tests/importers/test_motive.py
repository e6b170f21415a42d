"""The Motive CSV reader against hand-written exports in the layouts Motive 2 and 3 write."""

from __future__ import annotations

import numpy as np
import pytest

from hhi_ml.errors import HhiError
from hhi_ml.importers.motive import euler_from_quat, is_motive_csv, read_motive_csv
from hhi_ml.importers.naming import block_from_name, participant_from_name

# Motive 2 (format 1.23): quaternions in metres, a second rigid body, frame 2 of 'handle' occluded
MOTIVE2 = (
    "Format Version,1.23,Take Name,P03_block2,Take Notes,,Capture Frame Rate,100.000000,Export Frame Rate,"
    "100.000000,Capture Start Time,2019-08-23 03.12.45.344 PM,Total Frames in Take,4,Total Exported Frames,4,"
    "Rotation Type,Quaternion,Length Units,Meters,Coordinate Space,Global\n"
    "\n"
    ",Type,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,"
    "Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body\n"
    ",Name,handle,handle,handle,handle,handle,handle,handle,handle,trunk,trunk,trunk,trunk,trunk,trunk,trunk,trunk\n"
    ",ID,1,1,1,1,1,1,1,1,2,2,2,2,2,2,2,2\n"
    ",,Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error,"
    "Rotation,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error\n"
    "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,W,X,Y,Z,\n"
    "0,0.000000,0.000000,0.000000,0.000000,1.000000,0.100000,1.000000,-0.200000,0.000300,0,0,0,1,0,1.2,0,0.0004\n"
    "1,0.010000,0.000000,0.382683,0.000000,0.923880,0.110000,1.000000,-0.210000,0.000310,0,0,0,1,0,1.2,0,0.0004\n"
    "2,0.020000,,,,,,,,,0,0,0,1,0,1.2,0,0.0004\n"
    "3,0.030000,0.000000,0.000000,0.000000,2.000000,0.130000,1.000000,-0.230000,0.000290,0,0,0,1,0,1.2,0,0.0004\n"
)


def motive3(rows: str) -> str:
    """Motive 3 (format 1.25): its Parent row, XYZ Euler degrees, millimetres, an unlabelled marker."""
    return (
        "Format Version,1.25,Take Name,Take 2024-05-02 10.01.02 AM,Take Notes,,Capture Frame Rate,120.000000,"
        "Export Frame Rate,120.000000,Total Exported Frames,3,Rotation Type,XYZ,Length Units,Millimeters,"
        "Coordinate Space,Global\n"
        "\n"
        ",Type,Marker,Marker,Marker,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body,Rigid Body\n"
        ",Name,Unlabeled 1000,Unlabeled 1000,Unlabeled 1000,handle,handle,handle,handle,handle,handle,handle\n"
        ",ID,9F:D842698FB0A611F0,9F:D842698FB0A611F0,9F:D842698FB0A611F0,1,1,1,1,1,1,1\n"
        ",Parent,,,,,,,,,,\n"
        ",,Position,Position,Position,Rotation,Rotation,Rotation,Position,Position,Position,Mean Marker Error\n"
        "Frame,Time (Seconds),X,Y,Z,X,Y,Z,X,Y,Z,\n" + rows)


def write(tmp_path, text: str, name: str = "P03_block2.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_motive2_quaternions_in_metres_with_an_occluded_frame(tmp_path):
    path = write(tmp_path, MOTIVE2)
    assert is_motive_csv(path)
    take = read_motive_csv(path, ["handle", "trunk"])
    assert take.rate_hz == 100.0 and take.info["Take Name"] == "P03_block2"
    np.testing.assert_allclose(take.time, [0.0, 0.01, 0.02, 0.03])
    handle = take.bodies["handle"]
    np.testing.assert_allclose(handle.position[[0, 1, 3]], [[0.1, 1.0, -0.2], [0.11, 1.0, -0.21], [0.13, 1.0, -0.23]])
    assert np.isnan(handle.position[2]).all() and np.isnan(handle.orientation[2]).all()
    np.testing.assert_allclose(handle.orientation[1], [0, 0.382683, 0, 0.923880], atol=1e-6)  # 45° about y
    np.testing.assert_allclose(handle.orientation[3], [0, 0, 0, 1])  # normalised
    np.testing.assert_allclose(handle.marker_error[[0, 1, 3]], [0.0003, 0.00031, 0.00029])
    np.testing.assert_allclose(take.bodies["trunk"].position[:, 1], 1.2)
    assert take.lines.tolist() == [8, 9, 10, 11]


def test_motive3_euler_millimetres_found_by_labels_not_positions(tmp_path):
    quat = np.array([[0, np.sin(0.3), 0, np.cos(0.3)], [0.05, 0.2, -0.03, 1.0]])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    euler = euler_from_quat(quat, "XYZ")
    rows = "".join(f"{i},{i / 120:.6f},,,,{e[0]:.6f},{e[1]:.6f},{e[2]:.6f},{100 * (i + 1)}.0,1000.0,-500.0,0.3\n"
                   for i, e in enumerate(euler))
    take = read_motive_csv(write(tmp_path, motive3(rows)), [None])  # the only rigid body
    body = take.bodies["handle"]
    np.testing.assert_allclose(body.position, [[0.1, 1.0, -0.5], [0.2, 1.0, -0.5]])
    np.testing.assert_allclose(body.marker_error, [0.0003, 0.0003])
    same = np.sign(body.orientation[:, 3:4]) * body.orientation  # q and -q are one rotation
    np.testing.assert_allclose(same, np.sign(quat[:, 3:4]) * quat, atol=1e-6)
    assert take.rate_hz == 120.0


def test_marker_error_threshold_counts_frames_as_occluded(tmp_path):
    take = read_motive_csv(write(tmp_path, MOTIVE2), ["handle"], max_marker_error_m=0.000305)
    assert np.isnan(take.bodies["handle"].position[:, 0]).tolist() == [False, True, True, False]


@pytest.mark.parametrize("mutate, expected", [
    (lambda t: t.replace(",Name,", ",Label,"), r"P03_block2.csv: no 'Name' header row before line 7"),
    (lambda t: t.replace(",Type,", ",Kind,"), r"no 'Type' header row"),
    (lambda t: t.replace("Length Units,Meters", "Length Units,Inches"), r"line 1: Length Units 'Inches'"),
    (lambda t: t.replace("Rotation Type,Quaternion", "Rotation Type,Rodrigues"), r"Rotation Type 'Rodrigues'"),
    (lambda t: t.replace("2,0.020000,", "2,0.005000,"), r"line 10: Time 0.005 s goes back from 0.01 s"),
    (lambda t: t.replace("1,0.010000,0.000000,0.382683", "1,0.010000,0.000000,abc"),
     r"line 9: handle Rotation Y is 'abc'; expected a number or an empty cell"),
    (lambda t: t.replace("Frame,Time (Seconds)", "Fram,Time"), r"no 'Frame,Time \(Seconds\),…' header row"),
    (lambda t: t.replace("Format Version", "Version"), r"line 1: expected a Motive CSV export"),
    (lambda t: t.split("0,0.000000,")[0], r"no frames after the header"),
])
def test_bad_exports_are_one_line_naming_file_and_line(tmp_path, mutate, expected):
    path = write(tmp_path, mutate(MOTIVE2))
    with pytest.raises(HhiError, match=expected) as info:
        read_motive_csv(path, ["handle"])
    assert "\n" not in str(info.value)


def test_rigid_body_names_are_checked(tmp_path):
    path = write(tmp_path, MOTIVE2)
    with pytest.raises(HhiError, match=r"no rigid body 'wand' \(the export has handle, trunk\)"):
        read_motive_csv(path, ["wand"])
    with pytest.raises(HhiError, match=r"2 rigid bodies \(handle, trunk\); name the handle's"):
        read_motive_csv(path, [None])


def test_names_give_participant_and_block():
    assert participant_from_name("P03_block2.csv") == "P03"
    assert participant_from_name("Part6_Block1") == "P06"
    assert participant_from_name("Participant 12 forces") == "P12"
    assert participant_from_name("Sep_block1.txt") is None
    assert block_from_name("Part3_Block2_forces") == 2
    assert block_from_name("p01-block-10.csv") == 10
    assert block_from_name("P01.csv") is None
