"""`trace` and `static` give the command line's numbers, and their bad arguments raise
`SpecError` naming the argument."""

import numpy as np
import pytest

import sweep_gpu


def test_trace_arrays_equal_the_cli_trace_csv(run_cli, read_csv, tmp_path):
    got = sweep_gpu.trace(450, law="both", transient_revs=40, record_revs=3)
    run_cli("trace", "--speed-rad-s", 450, "--transient-revs", 40, "--record-revs", 3, "--out", tmp_path)
    want = read_csv(tmp_path / "trace_450rad_s" / "trace.csv")
    assert set(got) == {"hertz", "cubic"}
    for law, tr in got.items():
        mine = [i for i, v in enumerate(want["law"]) if v == law]
        assert tr.samples.shape == (len(mine), 5) and len(mine) == 3 * tr.steps_per_rev
        for i, col in enumerate(sweep_gpu._tools.TRACE_COLUMNS):
            expected = np.array([float(want[col][k]) for k in mine])
            np.testing.assert_array_equal(tr.samples[:, i], expected, err_msg=f"{law} {col}")
    x, y = got["hertz"].half_peak_to_peak_um()
    assert 1.0 < x < 1000.0 and 1.0 < y < 1000.0


def test_static_frame_equals_the_cli_static_csv(run_cli, read_csv, tmp_path):
    got = sweep_gpu.static(mass_kg=[250, 500], clearance_um=[10, 40])
    run_cli("static", "--mass-kg", "250,500", "--clearance-um", "10,40", "--out", tmp_path, "--csv", tmp_path / "cases.csv")
    want = read_csv(tmp_path / "cases.csv")
    assert list(got.columns) == list(want)
    assert len(got) == 8
    for col, values in want.items():
        if col == "law":
            assert list(got[col].astype(str)) == values
        elif col == "converged":
            assert list(got[col]) == [v == "true" for v in values]
        else:
            expected = np.array([float(v) if v else np.nan for v in values])
            np.testing.assert_array_equal(got[col].to_numpy(dtype=float), expected, err_msg=col)


def test_bad_arguments_name_themselves():
    with pytest.raises(sweep_gpu.SpecError) as e:
        sweep_gpu.trace(500, record_revs=0)
    assert e.value.key == "record_revs" and "record_revs" in str(e.value)
    with pytest.raises(ValueError, match="must be hertz, cubic or both"):
        sweep_gpu.trace(500, law="quadratic")
    with pytest.raises(sweep_gpu.SpecError) as e:
        sweep_gpu.static(mass_kg=-1)
    assert e.value.key == "mass_kg" and e.value.value == "-1"
