import numpy as np
import pytest
from msdpn_core.calibration._text import (
    KeyValueFile,
    geometry,
    parse_numbers,
    read_csv_matrix,
    read_text,
    read_yaml_mapping,
    yaml_numbers,
)
from msdpn_core.errors import CalibrationError, GeometryError


def test_key_value_file_keeps_raw_values_and_line_numbers(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text("calib_time: 09-Jan-2012 13:57:47\n\n  A: 1 2 3  \nB:\n")
    f = KeyValueFile(path)
    assert f.entries["calib_time"].value == "09-Jan-2012 13:57:47"  # only the first colon splits
    assert f.entries["A"].line == 3 and "B" in f
    np.testing.assert_array_equal(f.numbers("A", 3), [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(f.matrix("A", 1, 3), [[1.0, 2.0, 3.0]])
    with pytest.raises(CalibrationError, match=r"\[B, line 4\]: expected 2 numbers, got 0"):
        f.numbers("B", 2)
    with pytest.raises(CalibrationError, match=r"\[C\]: missing key; expected 1 numbers"):
        f.numbers("C", 1)


def test_key_without_name_is_rejected(tmp_path):
    path = tmp_path / "calib.txt"
    path.write_text("A: 1\n: 2\n")
    with pytest.raises(CalibrationError, match=r"\[line 2\]: expected 'KEY: numbers', got ': 2'"):
        KeyValueFile(path)


def test_parse_numbers_accepts_commas_and_checks_counts(tmp_path):
    np.testing.assert_array_equal(parse_numbers("1, 2,3 4e0", 4, tmp_path, "x"), [1, 2, 3, 4])
    np.testing.assert_array_equal(parse_numbers("5", None, tmp_path, "x"), [5])
    with pytest.raises(CalibrationError, match=r"\[x\]: expected numbers, got none"):
        parse_numbers(" , ", None, tmp_path, "x")
    with pytest.raises(CalibrationError, match=r"\[x\]: expected finite numbers"):
        parse_numbers("1 inf", 2, tmp_path, "x")


def test_read_csv_matrix_layouts(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("1,2\n3,4\n")
    np.testing.assert_array_equal(read_csv_matrix(path, 2, 2), [[1, 2], [3, 4]])
    np.testing.assert_array_equal(read_csv_matrix(path, 1, 4), [[1, 2, 3, 4]])
    with pytest.raises(
        CalibrationError, match=r"\[line 1\]: expected 3 numbers per row of a 2x3 matrix"
    ):
        read_csv_matrix(path, 2, 3)
    with pytest.raises(CalibrationError, match=r"\[lines 1-2\]: expected 9 numbers \(3x3\), got 4"):
        read_csv_matrix(path, 3, 3)


def test_read_text_failures(tmp_path):
    with pytest.raises(CalibrationError, match="expected a file, found a directory"):
        read_text(tmp_path)
    with pytest.raises(CalibrationError, match="file not found"):
        read_text(tmp_path / "missing")


def test_yaml_helpers(tmp_path):
    path = tmp_path / "a.yaml"
    path.write_text("a: [[1, 2], [3, 4.5]]\nb: [true]\n")
    data = read_yaml_mapping(path)
    np.testing.assert_array_equal(yaml_numbers(data["a"], 4, path, "a"), [1, 2, 3, 4.5])
    with pytest.raises(
        CalibrationError, match=r"\[b\]: expected 1 numbers, found non-numeric True"
    ):
        yaml_numbers(data["b"], 1, path, "b")
    with pytest.raises(CalibrationError, match=r"\[c\]: expected a list of 2 numbers, got '3'"):
        yaml_numbers(3, 2, path, "c")
    path.write_text("a: 1\n---\nb: 2\n")
    with pytest.raises(CalibrationError, match="expected one YAML document, found 2"):
        read_yaml_mapping(path)


def test_geometry_reports_against_the_key(tmp_path):
    def bad():
        raise GeometryError("rotation is not orthonormal")

    with pytest.raises(
        CalibrationError, match=r"\[Tr, line 5\]: rotation is not orthonormal"
    ) as info:
        geometry(tmp_path / "calib.txt", "Tr, line 5", bad)
    assert info.value.key == "Tr, line 5"
    assert geometry(tmp_path, "k", lambda: 7) == 7
