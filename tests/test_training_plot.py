"""The learning curve: progress.csv read back exactly, drawn, and bad files named."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from controllers.training_plot import PROGRESS_COLUMNS, plot_training_progress, read_progress


def _write(path, rows):
    path.write_text(
        ",".join(PROGRESS_COLUMNS) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows)
    )


def test_progress_is_read_back_column_by_column(tmp_path):
    csv = tmp_path / "progress.csv"
    _write(csv, [(2048, 1.5, "nan", 0.25, 3.5, 100.0), (4096, 3.0, "nan", 0.5, 7.25, 90.0)])
    cols = read_progress(csv)
    assert list(cols) == list(PROGRESS_COLUMNS)
    np.testing.assert_array_equal(cols["timesteps"], [2048, 4096])
    np.testing.assert_array_equal(cols["success_rate"], [0.25, 0.5])
    assert np.isnan(cols["level"]).all()


def test_curve_is_drawn_and_an_empty_log_draws_nothing(tmp_path):
    csv, png = tmp_path / "progress.csv", tmp_path / "progress.png"
    _write(csv, [(2048 * k, 1.5 * k, 0.1 * k, 0.05 * k, k, 100.0) for k in range(1, 11)])
    assert plot_training_progress(csv, png, "run")
    img = np.asarray(Image.open(png).convert("L"))
    assert img.shape == (550, 700) and img.std() > 5.0
    _write(csv, [])
    png.unlink()
    assert not plot_training_progress(csv, png) and not png.exists()


def test_a_file_that_is_not_a_progress_log_is_named(tmp_path):
    bad = tmp_path / "episodes.csv"
    bad.write_text("policy,seed\nppo,1\n")
    with pytest.raises(ValueError, match=r"episodes.csv.*header \('policy', 'seed'\)"):
        read_progress(bad)
    torn = tmp_path / "progress.csv"
    _write(torn, [(2048, 1.5, "nan", 0.25, 3.5, 100.0)])
    torn.write_text(torn.read_text() + "4096,3.0,n/a,0.5,7.25,90.0\n")
    with pytest.raises(ValueError, match=r"progress.csv.*n/a"):
        read_progress(torn)
    _write(torn, [(2048, 1.5, 0.25)])
    with pytest.raises(ValueError, match=r"progress.csv': rows of 3 values, not 6"):
        read_progress(torn)
