"""`squeal sweep`'s table: one header name per column, each over its numbers."""

from __future__ import annotations

import pytest

from squeal_model.cli import main


def test_sweep_table_header_names_each_column_apart(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sweep", "--mu-start", "0.28", "--mu-stop", "0.32", "--mu-step", "0.02"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = lines[0].split()
    assert header == ["mu", "state", "f_disc_Hz", "f_pad_translation_Hz", "f_pad_tilt_Hz", "max_growth_1/s"]
    rows = [line for line in lines[1:] if line.split()[1] in ("stable", "UNSTABLE")]
    assert len(rows) == 3
    for row in rows:
        assert len(row.split()) == len(header)
        # every number ends under the end of its column's name (right-aligned)
        for name in header[2:]:
            end = lines[0].index(name) + len(name)
            assert row[end - 1].isdigit() and (end == len(row) or row[end] == " ")
