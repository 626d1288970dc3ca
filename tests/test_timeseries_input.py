"""Reading ``timeseries.csv`` back (animate, checks): bounded, one line, no content echoed."""

import os
import threading

import numpy as np
import pytest

from pinodual import ResultsError
from pinodual.study.results import TIMESERIES_MAX_BYTES, read_timeseries

GOOD = "t,q0,eR0\n0,0.5,1e-3\n0.01,0.25,-2.5e-4\n"
SECRET = "root:$6$s3cr3tHash:19000:0:99999:7:::"

BAD = {
    "secret_first_line": (SECRET + "\n0,1\n", "line 1 is not a header of column names"),
    "secret_in_a_data_line": ("t,q0\n" + SECRET + "\n", "line 2, column 1: expected 2 numbers"),
    "secret_in_a_later_field": ("t,q0\n0,1\n0.1," + SECRET + "\n",
                                "line 3, column 2: expected 2 numbers"),
    "a_field_over_131072_characters": ("t,q0\n0," + "1" * 200_000 + "x\n", "expected 2 numbers"),
    "a_long_header_field": ("t," + "q" * 200_000 + "\n0,1\n", "line 1 is not a header"),
    "underscore_digits": ("t,q0\n0,1_0\n", "line 2, column 2: expected 2 numbers"),
    "arabic_indic_digits": ("t,q0\n0,\u0661\n", "not ASCII text"),
    "short_row": ("t,q0\n0,1\n0.1\n", "line 3: expected 2 numbers"),
    "header_only": ("t,q0\n", "no data rows"),
    "empty": ("", "empty file"),
    "binary": ("\x00\x01\x02", "line 1 is not a header"),
    "latin1": ("t,q\xe9\n0,1\n", "not ASCII text"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_a_bad_timeseries_is_one_line_naming_the_place_not_the_content(tmp_path, case):
    text, fragment = BAD[case]
    (tmp_path / "timeseries.csv").write_bytes(text.encode("utf-8"))
    with pytest.raises(ResultsError) as info:
        read_timeseries(tmp_path)
    message = str(info.value)
    assert fragment in message, message
    assert "\n" not in message and len(message) < 400
    assert "s3cr3t" not in message and "root:" not in message


@pytest.mark.parametrize("ending", ["\n", "\r\n"])
def test_a_good_timeseries_reads_exactly(tmp_path, ending):
    (tmp_path / "timeseries.csv").write_text(GOOD.replace("\n", ending), newline="")
    header, table = read_timeseries(tmp_path)
    assert header == ["t", "q0", "eR0"]
    np.testing.assert_array_equal(table, [[0, 0.5, 1e-3], [0.01, 0.25, -2.5e-4]])


def test_old_mac_line_endings_are_refused_cleanly(tmp_path):
    (tmp_path / "timeseries.csv").write_bytes(GOOD.replace("\n", "\r").encode())
    with pytest.raises(ResultsError, match=r"not a header of column names|expected"):
        read_timeseries(tmp_path)


def _bounded(fn, seconds=30.0):
    box = {}

    def target():
        try:
            fn()
        except BaseException as exc:  # the test looks at what was raised
            box["exc"] = exc

    worker = threading.Thread(target=target, daemon=True)
    worker.start()
    worker.join(seconds)
    assert not worker.is_alive(), "reading blocked"
    return box.get("exc")


SPECIAL = {
    "fifo": lambda p: os.mkfifo(p),
    "link_to_dev_zero": lambda p: p.symlink_to("/dev/zero"),
    "a_folder": lambda p: p.mkdir(),
    "sparse_over_the_cap": lambda p: os.truncate(p.open("wb").name, TIMESERIES_MAX_BYTES + 1),
}


@pytest.mark.parametrize("case", sorted(SPECIAL))
def test_special_and_oversized_files_are_refused_without_reading_them(tmp_path, case):
    SPECIAL[case](tmp_path / "timeseries.csv")
    exc = _bounded(lambda: read_timeseries(tmp_path))
    assert isinstance(exc, ResultsError), exc
    assert "timeseries.csv" in str(exc) and "\n" not in str(exc)


def test_a_missing_timeseries_names_the_folder(tmp_path):
    with pytest.raises(ResultsError, match=r"no timeseries\.csv in this folder"):
        read_timeseries(tmp_path)
