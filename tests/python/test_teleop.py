"""`rmis.pipeline.teleop`: the demo run writes its log, plot and summary."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rmis.control import RunLog
from rmis.pipeline import teleop


def test_teleop_writes_log_plot_and_summary(tmp_path):
    result = teleop("planar", seconds=1.5, out_dir=tmp_path, seed=2)
    for path in (result.log_csv, result.log_npz, result.plot_png, result.summary_json):
        assert path.is_file() and path.parent == tmp_path
    assert result.plot_png.read_bytes().startswith(b"\x89PNG")
    summary = json.loads(result.summary_json.read_text())
    assert summary == pytest.approx(result.summary)
    assert summary["phantom"] == "planar" and summary["ticks"] == 751
    assert summary["fault"] == "none"
    assert summary["max_rcm_error_mm"] < 0.1
    back = RunLog.from_npz(result.log_npz)
    assert np.array_equal(back.tip_position, result.log.tip_position)
    header = result.log_csv.read_text().splitlines()[0]
    assert header.startswith("t,x_desired_x")


def test_teleop_rejects_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match=r"^seconds"):
        teleop(seconds=0.0, out_dir=tmp_path)
    with pytest.raises(ValueError, match=r"^seed"):
        teleop(seconds=1.0, out_dir=tmp_path, seed="x")
    with pytest.raises(ValueError, match=r"^phantom"):
        teleop(phantom="no-such-phantom", seconds=1.0, out_dir=tmp_path)
