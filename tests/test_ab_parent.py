"""The same-run A/B script: its pairing of the figures and its one-line input errors."""

import pytest

from benchmarks.speed import ab_parent


def test_the_ratio_is_the_median_of_back_to_back_pairs():
    raw = {
        f: {"before": [100.0, 200.0, 400.0], "after": [110.0, 180.0, 400.0]}
        for f in ab_parent.FIGURES
    }
    rows = ab_parent.summary(raw)
    assert len(rows) == len(ab_parent.FIGURES)
    label, before, after, ratio, unit = rows[0]
    assert (before, after) == (200.0, 180.0)
    assert ratio == pytest.approx(1.0)  # pairs 1.1, 0.9, 1.0; the medians' ratio would say 0.9


def test_unequal_sides_are_refused():
    raw = {f: {"before": [1.0, 2.0], "after": [1.0]} for f in ab_parent.FIGURES}
    with pytest.raises(ValueError):
        ab_parent.summary(raw)


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--rounds", "0"], "rounds must be at least 1, got 0"),
        (["--before", "nosuchref"], "nosuchref"),
    ],
)
def test_bad_input_is_one_line_and_exit_status_2(argv, needle, capsys):
    with pytest.raises(SystemExit) as exc:
        ab_parent.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and needle in err
    assert err.startswith("python -m benchmarks.speed.ab_parent: error:")
