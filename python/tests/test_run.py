"""`sweep_gpu.run`: the DataFrames equal the command line's CSV value for value, the Parquet
files carry types and units that pandas, polars and xarray see, bad specs raise with the key
named, and a run leaves the GIL free and stops on Ctrl-C."""

import json
import math
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import sweep_gpu

# A small sweep (2 laws × 4 speeds × 2 clearances = 16 points, about a second).
SMALL = {
    "name": "small",
    "mode": "independent",
    "laws": {"enabled": ["hertz", "cubic"]},
    "rotor": {"damping_n_s_per_m": 5000},
    "axes": {"speed_rad_s": [300, 500, 700, 900], "clearance_um": [10, 20], "eccentricity_um": 20, "mass_kg": 500},
    "integration": {"steps_per_rev": 256, "transient_revs": 64, "record_revs": 32},
    "output": {"dir": "out/small", "poincare": True, "figures": False},
}


def column_values(frame: pd.DataFrame, name: str) -> list:
    """A DataFrame column as Python values, nulls as None."""
    return [None if (v is None or (isinstance(v, float) and math.isnan(v)) or v is pd.NA) else v for v in frame[name]]


def parsed(text: str, like):
    """A CSV field as the value a DataFrame holds (the same type as `like`)."""
    if text == "":
        return None
    if isinstance(like, (bool, np.bool_)):
        return {"true": True, "false": False}[text]
    if isinstance(like, (int, np.integer)):
        return int(text)
    if isinstance(like, (float, np.floating)):
        return float(text)
    return text


def assert_frame_equals_csv(frame: pd.DataFrame, csv: dict, what: str):
    assert list(frame.columns) == list(csv), what
    for name, texts in csv.items():
        got = column_values(frame, name)
        like = next((v for v in got if v is not None), "")
        want = [parsed(t, like) for t in texts]
        assert got == want, f"{what}: column {name} differs"


@pytest.fixture(scope="module")
def quick(root, run_cli, tmp_path_factory):
    """sweeps/quick.toml run by the CLI and by Python, both on the CPU."""
    base = tmp_path_factory.mktemp("quick")
    run_cli("run", root / "sweeps" / "quick.toml", "--backend", "cpu", "--out", base / "cli", "--quiet")
    res = sweep_gpu.run(root / "sweeps" / "quick.toml", backend="cpu", out=base / "py", progress=False, figures=False)
    return base / "cli", res


def test_points_frame_equals_the_cli_points_csv_of_quick(quick, read_csv):
    cli_dir, res = quick
    cli = read_csv(cli_dir / "points.csv")
    assert len(res.points) == 2000 == len(cli["point_id"])
    assert_frame_equals_csv(res.points, cli, "points")
    assert_frame_equals_csv(res.poincare, read_csv(cli_dir / "poincare.csv"), "poincare")
    assert_frame_equals_csv(res.spectra, read_csv(cli_dir / "spectra.csv"), "spectra")
    assert len(res.spectra) == 2000 * 2 * 8, "the default: 8 peaks per point and coordinate"
    assert res.manifest["rows"] == 2000
    # Not a CSV round trip: the frames come from Parquet, typed.
    assert res.points["speed_rad_s"].dtype == np.float64


def test_pandas_and_polars_read_points_parquet_with_types_and_units(quick):
    import polars as pl

    _, res = quick
    path = res.dir / "points.parquet"
    frame = pd.read_parquet(path)
    for name in ("law", "direction", "motion"):
        assert isinstance(frame[name].dtype, pd.CategoricalDtype), name
    assert set(frame["law"].cat.categories) == {"hertz", "cubic"}
    assert frame["point_id"].dtype == np.int64 and frame["steps_per_rev"].dtype == np.int64
    assert frame["x_half_p2p_um"].dtype == np.float64 and frame["settled"].dtype == np.bool_
    lazy = pl.read_parquet(path)
    assert lazy.schema["law"] == pl.Categorical and lazy.schema["motion"] == pl.Categorical
    assert lazy.schema["speed_rad_s"] == pl.Float64 and lazy.schema["point_id"] == pl.Int64
    assert lazy.schema["settled"] == pl.Boolean
    assert lazy["x_half_p2p_um"].to_list() == frame["x_half_p2p_um"].tolist()
    units = {f.name: (f.metadata or {}).get(b"unit", b"").decode() for f in pq.read_schema(path)}
    assert units["speed_rad_s"] == "rad/s" and units["clearance_um"] == "um" and units["mass_kg"] == "kg"
    assert units["lyap1_per_s"] == "1/s" and units["x_half_p2p_um"] == "um" and units["law"] == ""
    assert res.units()["damping_n_s_per_m"] == units["damping_n_s_per_m"] != ""
    meta = pq.read_metadata(path)
    assert meta.row_group(0).column(0).compression == "ZSTD"


def test_to_xarray_is_a_dataset_over_the_swept_axes_with_units(quick):
    _, res = quick
    ds = res.to_xarray()
    assert dict(ds.sizes) == {
        "law": 2,
        "direction": 1,
        "speed_rad_s": 40,
        "clearance_um": 25,
        "eccentricity_um": 1,
        "mass_kg": 1,
    }
    assert ds["x_half_p2p_um"].attrs["units"] == "um" and ds["speed_rad_s"].attrs["units"] == "rad/s"
    row = res.points.iloc[123]
    cell = ds["x_half_p2p_um"].sel(
        law=row["law"],
        direction=row["direction"],
        speed_rad_s=row["speed_rad_s"],
        clearance_um=row["clearance_um"],
    )
    assert float(cell.squeeze()) == row["x_half_p2p_um"]
    # The cell leads back to its row (and so to its Poincaré and spectrum rows), and the
    # dataset names the sweep, not the directory it was written to.
    at = {k: row[k] for k in ("law", "direction", "speed_rad_s", "clearance_um")}
    assert int(ds["point_id"].sel(**at).squeeze()) == row["point_id"]
    assert ds.attrs["sweep"] == "quick" and res.dir.name == "py"


def test_sel_nearest_works_beside_the_word_axes(quick):
    _, res = quick
    ds = res.to_xarray()
    row = res.points.iloc[321]
    cell = ds["x_half_p2p_um"].sel(
        law=row["law"],
        direction=row["direction"],
        speed_rad_s=row["speed_rad_s"] + 0.4,
        clearance_um=row["clearance_um"] - 0.1,
        method="nearest",
    )
    assert float(cell.squeeze()) == row["x_half_p2p_um"]
    # A word is still matched exactly: a wrong one is a KeyError, never the "nearest" law.
    with pytest.raises(KeyError):
        ds["x_half_p2p_um"].sel(law="herz", speed_rad_s=500, method="nearest")


def test_poincare_and_spectra_datasets_hold_the_tables_rows(quick):
    _, res = quick
    row = res.points.iloc[77]
    at = {k: row[k] for k in ("law", "direction", "speed_rad_s", "clearance_um")}
    pc = res.to_xarray("poincare")
    samples = res.poincare[res.poincare["point_id"] == row["point_id"]]
    assert pc.sizes["rev"] == samples["rev"].max() + 1 == len(samples)
    assert pc.attrs["table"] == "poincare" and pc["x_um"].attrs["units"] == "um"
    got = pc["x_um"].sel(**at).squeeze().values
    np.testing.assert_array_equal(got, samples.sort_values("rev")["x_um"].to_numpy())
    sp = res.to_xarray("spectra")
    peaks = res.spectra[(res.spectra["point_id"] == row["point_id"]) & (res.spectra["coord"] == "y")]
    assert len(peaks) > 0 and set(sp["coord"].values) == {"x", "y"}
    line = sp["amplitude_um"].sel(coord="y", **at).squeeze()
    for order, amp in zip(peaks["order"], peaks["amplitude_um"]):
        assert float(line.sel(order=order)) == amp
    # Every other order of this point is a peak of some other point only: NaN here.
    assert int(line.notnull().sum()) == len(peaks)
    with pytest.raises(ValueError, match="points, poincare, spectra"):
        res.to_xarray("jumps")


def test_point_gives_a_row_with_its_section_and_spectrum(quick, tmp_path):
    cli, res = quick
    row = res.points.iloc[200]
    p = res.point(law=row["law"], speed_rad_s=row["speed_rad_s"] + 1.0, clearance_um=row["clearance_um"])
    assert p.row["point_id"] == row["point_id"] and p.row["x_half_p2p_um"] == row["x_half_p2p_um"]
    assert len(p.poincare) == len(res.poincare) // len(res.points) > 0
    assert (p.poincare["point_id"] == row["point_id"]).all() and (p.spectrum["point_id"] == row["point_id"]).all()
    assert set(p.spectrum["coord"]) == {"x", "y"}
    assert res.point(point_id=int(row["point_id"])).row["speed_rad_s"] == row["speed_rad_s"]
    # Too little named, a wrong word, a wrong name: each says what to choose from.
    with pytest.raises(ValueError, match="name speed_rad_s, clearance_um too"):
        res.point(law="hertz")
    with pytest.raises(ValueError, match="no point with law = 'herz'; the run has cubic, hertz"):
        res.point(law="herz", speed_rad_s=500, clearance_um=20)
    with pytest.raises(ValueError, match="not colour"):
        res.point(colour="red")
    # report(): the run's page; a directory without one says how to write it.
    page = sweep_gpu.Result(cli, "").report(open_browser=False)
    assert page == cli / "report.html" and "<html" in page.read_text()[:200].lower()
    with pytest.raises(FileNotFoundError, match="sweep-gpu plot"):
        sweep_gpu.Result(tmp_path, "").report(open_browser=False)


def test_parquet_files_say_which_sweep_they_belong_to(quick):
    _, res = quick
    for table in ("points", "poincare", "spectra"):
        meta = pq.read_metadata(res.dir / f"{table}.parquet").metadata
        assert meta[b"sweep_gpu.table"] == table.encode()
        assert meta[b"sweep_gpu.spec_name"] == b"quick"
        assert meta[b"sweep_gpu.spec_sha256"].decode() == res.manifest["spec_sha256"]
        assert meta[b"sweep_gpu.version"].decode() == res.manifest["version"] == sweep_gpu.__version__
    # The spectra carry their point's axes, so they are read without a join on points.
    sp = res.spectra.merge(res.points[["point_id", "speed_rad_s", "mass_kg"]], on="point_id", suffixes=("", "_p"))
    assert (sp["speed_rad_s"] == sp["speed_rad_s_p"]).all() and (sp["mass_kg"] == sp["mass_kg_p"]).all()


def test_a_dict_a_toml_string_and_a_file_run_the_same(tmp_path):
    a = sweep_gpu.run(SMALL, backend="cpu", progress=False)
    toml_text = sweep_gpu._native.spec_toml_from_json(json.dumps(SMALL))
    b = sweep_gpu.run(toml_text, backend="cpu", progress=False)
    (tmp_path / "small.toml").write_text(toml_text)
    c = sweep_gpu.run(str(tmp_path / "small.toml"), backend="cpu", out=tmp_path / "out", progress=False)
    assert len(a.points) == 16
    for other in (b, c):
        pd.testing.assert_frame_equal(a.points.drop(columns="backend"), other.points.drop(columns="backend"))
    # Without `out` the run lives in a temporary directory as long as its result.
    where = a.dir
    assert (where / "points.parquet").is_file() and not (where / "figures").exists()
    del a
    assert not where.exists()


def test_a_bad_spec_raises_the_cli_message_with_the_key(root, run_cli, tmp_path):
    bad = dict(SMALL, axes=dict(SMALL["axes"], clearance_um=[10, -5]))
    text = sweep_gpu._native.spec_toml_from_json(json.dumps(bad))
    path = tmp_path / "bad.toml"
    path.write_text(text)
    done = run_cli("run", path, "--out", tmp_path / "o", check=False)
    assert done.returncode == 2
    with pytest.raises(ValueError) as e:
        sweep_gpu.run(str(path), progress=False)
    assert isinstance(e.value, sweep_gpu.SpecError)
    assert done.stderr.strip() == f"error: {e.value}"
    assert e.value.key == "axes.clearance_um" and "-5" in e.value.value
    with pytest.raises(sweep_gpu.SpecError, match="unknown key `output.colour`") as e:
        sweep_gpu.run(dict(SMALL, output=dict(SMALL["output"], colour="red")), progress=False)
    # An unknown key is named too, and the classes print as the package names them. A dict's
    # errors cite no line of the TOML written from it.
    assert e.value.key == "output.colour" and e.value.value == "output.colour"
    assert "line" not in str(e.value)
    with pytest.raises(sweep_gpu.SpecError, match="^<dict>: invalid `axes.clearance_um`") as e:
        sweep_gpu.run(bad, progress=False)
    assert "line" not in str(e.value)
    assert type(e.value).__module__ == "sweep_gpu" and sweep_gpu.SweepError.__module__ == "sweep_gpu"
    with pytest.raises(sweep_gpu.SpecError, match="backend"):
        sweep_gpu.run(SMALL, backend="tpu", progress=False)


def test_the_gil_is_free_while_the_engine_integrates():
    ticks = []
    running = threading.Event()

    def count():
        while running.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.002)

    spec = dict(SMALL, axes=dict(SMALL["axes"], speed_rad_s=[200, 400, 600, 800, 1000, 1200], clearance_um=[10, 20, 40]))
    running.set()
    t = threading.Thread(target=count)
    t.start()
    start = time.perf_counter()
    try:
        sweep_gpu.run(spec, backend="cpu", progress=False)
    finally:
        end = time.perf_counter()
        running.clear()
        t.join()
    during = [x for x in ticks if start < x < end]
    # With the GIL held the counter would run only at the 0.1 s progress polls (about 10 per
    # second); free, it runs every 2 ms (about 500 per second, less on a loaded machine).
    assert len(during) > 50 * (end - start), (len(during), end - start)


CHILD = r"""
import sys, sweep_gpu
spec, out = sys.argv[1], sys.argv[2]
said = []
def progress(done, total):
    if done and not said:
        said.append(print("integrating", flush=True))
try:
    sweep_gpu._native.run(open(spec).read(), spec, backend="cpu", out=out, chunk_lanes=2, progress=progress)
except KeyboardInterrupt as e:
    print("KeyboardInterrupt:", e, flush=True)
    sys.exit(3)
print("finished", flush=True)
"""


def slow_spec(tmp_path, transient_revs: int):
    """`slow.toml` in `tmp_path`: 48 points of at least `transient_revs` revolutions."""
    speeds = {"from": 200, "to": 900, "steps": 12}
    spec = dict(SMALL, axes=dict(SMALL["axes"], speed_rad_s=speeds, clearance_um=[10, 20]))
    spec["integration"] = dict(spec["integration"], transient_revs=transient_revs)
    path = tmp_path / "slow.toml"
    path.write_text(sweep_gpu._native.spec_toml_from_json(json.dumps(spec)))
    return path


def test_ctrl_c_stops_the_run_and_resume_finishes_it(tmp_path):
    # 48 points of at least 2000 revolutions: several seconds, in 24 chunks of 2 lanes.
    path = slow_spec(tmp_path, 2000)
    out = tmp_path / "out"
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path), str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # Ctrl-C once the first chunk is in.
    assert child.stdout.readline() == "integrating\n"
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=60)
    assert child.returncode == 3, (child.returncode, stdout, stderr)
    assert "KeyboardInterrupt: the run was interrupted" in stdout and "resume=True" in stdout
    assert not (out / "points.parquet").exists(), "an interrupted run published its tables"
    resumed = sweep_gpu.run(str(path), backend="cpu", out=out, progress=False, resume=True)
    fresh = sweep_gpu.run(str(path), backend="cpu", progress=False)
    assert [e["event"] for e in resumed.manifest["history"]][:3] == ["started", "interrupted", "resumed"]
    pd.testing.assert_frame_equal(resumed.points, fresh.points)


def test_progress_reaches_the_total(tmp_path):
    seen = []
    sweep_gpu._native.run(
        sweep_gpu._native.spec_toml_from_json(json.dumps(SMALL)),
        sweep_gpu._native.DICT_LABEL,
        backend="cpu",
        out=str(tmp_path / "out"),
        figures=False,
        progress=lambda done, total: seen.append((done, total)),
    )
    assert seen and seen[-1] == (16, 16)
    assert all(a[0] <= b[0] for a, b in zip(seen, seen[1:]))


def test_an_exception_in_the_progress_callback_stops_the_run(tmp_path):
    def broken(done, total):
        raise ZeroDivisionError("progress display broke")

    out = tmp_path / "out"
    with pytest.raises(ZeroDivisionError, match="progress display broke"):
        sweep_gpu._native.run(
            sweep_gpu._native.spec_toml_from_json(json.dumps(SMALL)),
            sweep_gpu._native.DICT_LABEL,
            backend="cpu",
            out=str(out),
            chunk_lanes=2,
            progress=broken,
        )
    assert not (out / "points.parquet").exists(), "a stopped run published its tables"


def test_a_harmonic_balance_run_has_branches_and_folds_frames():
    spec = {
        "name": "hb",
        "mode": "harmonic-balance",
        "laws": {"enabled": ["hertz"]},
        "axes": {"speed_rad_s": {"from": 480, "to": 720, "steps": 13}, "clearance_um": [20]},
        "harmonic_balance": {"harmonics_shaft": 4, "harmonics_vc": 3, "stability_revs": 32},
        "output": {"dir": "out/hb", "figures": False},
    }
    res = sweep_gpu.run(spec, progress=False)
    assert res.points is None
    b, f = res.branches, res.folds
    assert b["on_grid"].dtype == bool and b["stable"].dtype == bool
    assert isinstance(b["law"].dtype, pd.CategoricalDtype) and isinstance(f["kind"].dtype, pd.CategoricalDtype)
    assert res.arrow("branches").schema.field("x_half_p2p_um").metadata[b"unit"] == b"um"
    # Every speed of the axis is solved exactly on some branch, and the S-curve has its folds
    # and an unstable middle branch.
    grid = set(b.loc[b["on_grid"], "speed_rad_s"])
    assert {480.0, 600.0, 720.0} <= grid
    assert {"speed_min", "speed_max"} <= set(f["kind"])
    at600 = b[b["on_grid"] & (b["speed_rad_s"] == 600.0)]
    assert (~at600["stable"]).any() and at600["stable"].any()


def test_categoricals_carry_the_declared_sets_so_concat_keeps_them(tmp_path):
    a = sweep_gpu.run(SMALL, backend="cpu", progress=False)
    b = sweep_gpu.run(dict(SMALL, laws={"enabled": ["cubic"]}), backend="cpu", progress=False)
    declared = sweep_gpu._native.categories()
    for col in ("law", "direction", "motion", "verdict"):
        assert list(a.points[col].cat.categories) == declared[col], col
    both = pd.concat([a.points, b.points], ignore_index=True)
    for col in ("law", "motion", "verdict"):
        assert isinstance(both[col].dtype, pd.CategoricalDtype), col
    assert set(declared["motion"]) >= {"P1", "torus", "torus/P2", "chaotic", "failed"}
    assert list(a.spectra["coord"].cat.categories) == ["x", "y"]


def test_a_mistyped_path_is_reported_as_a_path_not_parsed_as_toml(tmp_path):
    with pytest.raises(sweep_gpu.SpecError, match="tiny.tml"):
        sweep_gpu.run(str(tmp_path / "tiny.tml"), progress=False)


CHILD_TMP = r"""
import sys, sweep_gpu
print("started", flush=True)
try:
    sweep_gpu.run(sys.argv[1], backend="cpu", progress=False, chunk_lanes=2)
except KeyboardInterrupt as e:
    print("KeyboardInterrupt:", e, flush=True)
    sys.exit(3)
print("finished", flush=True)
"""


def test_ctrl_c_of_a_run_without_out_says_it_cannot_be_resumed(tmp_path):
    path = slow_spec(tmp_path, 4000)
    child = subprocess.Popen([sys.executable, "-c", CHILD_TMP, str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert child.stdout.readline() == "started\n"
    time.sleep(1.5)
    child.send_signal(signal.SIGINT)
    stdout, stderr = child.communicate(timeout=60)
    assert child.returncode == 3, (child.returncode, stdout, stderr)
    assert "cannot be resumed" in stdout and "out=" in stdout and "resume=True" not in stdout, stdout
