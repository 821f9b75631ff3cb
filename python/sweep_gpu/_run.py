"""``run`` and ``check``: a sweep spec (a path, TOML text or a dict) through the engine, and the
:class:`Result` that reads its tables from the run directory's Parquet files."""

from __future__ import annotations

import functools
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Mapping, NamedTuple, Optional, Union

import pyarrow.parquet as pq

from . import _native

SpecLike = Union[str, os.PathLike, Mapping[str, Any]]
SpecError = _native.SpecError

#: The swept axes of a point, in the order of the tables' columns.
AXES = ("speed_rad_s", "clearance_um", "eccentricity_um", "mass_kg")
#: The columns that tell apart the rows of one parameter point (besides the axes).
POINT_KEYS = ("law", "direction")
#: Everything that names a point besides its ``point_id``, in the order of the Datasets' dims.
_POINT_COORDS = (*POINT_KEYS, *AXES, "initial_state")


def _spec_text(spec: SpecLike) -> tuple[str, str, Optional[str]]:
    """The spec's TOML text, its name in messages and its path (when it is a file)."""
    if isinstance(spec, Mapping):
        return _native.spec_toml_from_json(json.dumps(spec)), _native.DICT_LABEL, None
    one_line = isinstance(spec, str) and "\n" not in spec
    # A one-line string without `=` holds no TOML key: it is a path (perhaps mistyped), never
    # spec text.
    if isinstance(spec, os.PathLike) or (one_line and (spec.endswith(".toml") or os.path.isfile(spec) or "=" not in spec)):
        path = os.fspath(spec)
        try:
            text = Path(path).read_text()
        except OSError as e:
            raise SpecError(f"cannot read spec {path}: {e}") from e
        return text, path, path
    if isinstance(spec, str):
        return spec, "<string>", None
    raise TypeError(f"spec must be a path, TOML text or a dict, not {type(spec).__name__}")


def check(spec: SpecLike) -> str:
    """``sweep-gpu check``: the plan, its memory and its cost, without running it."""
    text, label, _ = _spec_text(spec)
    return _native.check(text, label)


def _progress_bar(enabled: bool):
    """A tqdm bar and the callback that moves it, or ``(None, None)``."""
    if not enabled:
        return None, None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=None, unit="point", desc="sweep")

    def update(done: int, total: Optional[int]) -> None:
        if total is not None and bar.total != total:
            bar.total = total
        bar.n = done
        bar.refresh()

    return bar, update


def run(
    spec: SpecLike,
    backend: str = "auto",
    out: Optional[Union[str, os.PathLike]] = None,
    progress: bool = True,
    resume: bool = False,
    figures: Optional[bool] = None,
    chunk_lanes: Optional[int] = None,
) -> "Result":
    """Runs a sweep spec and returns its :class:`Result`.

    ``spec`` is a path to a ``.toml`` file, TOML text or a dict of the same tables.
    ``backend`` is ``"auto"`` (a GPU if there is one, else the CPU), ``"gpu"`` or ``"cpu"``.
    ``out`` is the output directory; ``None`` runs into a temporary directory that lives as
    long as the result (figures are then off unless ``figures=True``). The GIL is released while
    the engine integrates; ``progress`` shows a tqdm bar when tqdm is installed. Ctrl-C stops
    the run and raises ``KeyboardInterrupt``; the finished chunks stay staged in ``out``, and the
    same call with ``resume=True`` finishes it (with ``out=None`` nothing stays, and the message
    says so). A bad spec raises :class:`SpecError` (a ``ValueError``)
    with the command line's message.
    """
    text, label, path = _spec_text(spec)
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory(prefix="sweep-gpu-")
        out = Path(tmp.name) / "run"
        if figures is None:
            figures = False
    bar, update = _progress_bar(progress)
    try:
        directory, summary = _native.run(
            text,
            label,
            path=path,
            backend=backend,
            out=os.fspath(out),
            resume=resume,
            chunk_lanes=chunk_lanes,
            figures=figures,
            progress=update,
        )
    except KeyboardInterrupt:
        if tmp is None:
            raise
        # The staging lives in the temporary directory, which goes with this frame: no resume.
        raise KeyboardInterrupt(
            "the run was interrupted; it ran in a temporary directory (out=None), which is removed, so it "
            "cannot be resumed: give out= to keep an interrupted run resumable"
        ) from None
    finally:
        if bar is not None:
            bar.close()
    return Result(Path(directory), summary, tmp)


@functools.lru_cache(maxsize=None)
def _categories() -> dict:
    return _native.categories()


def _declared(frame):
    """``frame`` with every categorical column of a closed set given that whole set, in the
    engine's order (a file holds only the values it met, in the order it met them), so that
    ``pd.concat`` of two runs keeps the columns categorical. A value outside the set (a newer
    engine's) is kept, after the declared ones."""
    for col, declared in _categories().items():
        if col in frame and hasattr(frame[col], "cat"):
            extra = [c for c in frame[col].cat.categories if c not in declared]
            frame[col] = frame[col].cat.set_categories(list(declared) + extra)
    return frame


class Result:
    """A finished run: its directory, summary and tables.

    ``points``, ``poincare``, ``spectra`` and ``basins`` are pandas DataFrames read from the
    run's Parquet files (through Arrow, categorical ``law``/``direction``/``motion``); a table
    the spec did not ask for is ``None``. A harmonic-balance run (or a continuation with
    ``[harmonic_balance]``) has ``branches`` and ``folds`` too. ``manifest`` is ``manifest.json`` as a dict.
    ``arrow(name)`` gives a table as a ``pyarrow.Table``, with the unit of each column in its
    field metadata (``b"unit"``).
    """

    def __init__(self, directory: Path, summary: str, tmp: Optional[tempfile.TemporaryDirectory] = None):
        self.dir = directory
        self.summary = summary
        # Keeps a temporary run directory alive as long as the result.
        self._tmp = tmp

    def __repr__(self) -> str:
        return f"<sweep_gpu.Result {self.dir}: {self.summary.splitlines()[0] if self.summary else ''}>"

    def arrow(self, name: str):
        """Table ``name`` (``points``, ``poincare``, ``spectra``, ``basins``, ``branches``,
        ``folds``) as a pyarrow Table, or ``None`` when the run did not write it."""
        path = self.dir / f"{name}.parquet"
        if not path.is_file():
            return None
        return pq.read_table(path)

    def _frame(self, name: str):
        table = self.arrow(name)
        if table is None:
            return None
        return _declared(table.to_pandas())

    @functools.cached_property
    def points(self):
        """``points.parquet``: one row per point × law × direction."""
        return self._frame("points")

    @functools.cached_property
    def poincare(self):
        """``poincare.parquet``: the once-per-revolution samples of every point."""
        return self._frame("poincare")

    @functools.cached_property
    def spectra(self):
        """``spectra.parquet``: the spectral peaks (or full spectra) of every point."""
        return self._frame("spectra")

    @functools.cached_property
    def basins(self):
        """``basins.parquet``: the attractor of every basin-grid cell (with ``[initial]``)."""
        return self._frame("basins")

    @functools.cached_property
    def branches(self):
        """``branches.parquet``: every harmonic-balance solution, in arclength order per branch
        (``on_grid`` rows at exactly a speed of the axis; ``stable`` and ``lyap1_per_s``)."""
        return self._frame("branches")

    @functools.cached_property
    def folds(self):
        """``folds.parquet``: the folds (``speed_max``, ``speed_min``) and changes of stability
        of every branch."""
        return self._frame("folds")

    @functools.cached_property
    def manifest(self) -> dict:
        """``manifest.json``: provenance, accounting and every file's SHA-256."""
        return json.loads((self.dir / "manifest.json").read_text())

    def units(self, name: str = "points") -> dict:
        """The unit of every column of table ``name`` that has one (``{"speed_rad_s": "rad/s", …}``)."""
        table = self.arrow(name)
        if table is None:
            return {}
        return {
            f.name: f.metadata[b"unit"].decode()
            for f in table.schema
            if f.metadata and b"unit" in f.metadata
        }

    def to_xarray(self, table: str = "points"):
        """Table ``table`` as an ``xarray.Dataset`` over its point's coordinates, every variable
        and coordinate with its unit in ``attrs["units"]``.

        - ``"points"``: over ``law``, ``direction``, the four swept axes (and ``initial_state``
          for ensembles); ``point_id`` is kept as a variable, so that a cell leads back to its
          Poincaré and spectrum rows.
        - ``"poincare"``: the same coordinates and ``rev``, the revolution of each sample.
        - ``"spectra"``: the same coordinates, ``coord`` (``x``/``y``) and ``order`` (the
          frequency over the shaft's); the peaks of one point at other orders than another's
          are NaN there.

        The word axes (``law``, ``direction``, ``initial_state``, ``coord``) are picked by their
        exact label even when ``.sel(..., method="nearest")`` looks up the numeric ones.
        ``attrs["sweep"]`` is the spec's name, ``attrs["source"]`` the run directory.
        """
        import xarray as xr  # noqa: F401  (an optional dependency: pip install xarray)

        if table not in _XARRAY_DIMS:
            raise ValueError(f"table must be one of {', '.join(_XARRAY_DIMS)}, not {table!r}")
        df = self._frame(table)
        if df is None:
            raise ValueError(f"this run has no {table} table (the spec did not ask for it)")
        if table != "points" and "initial_state" in self.points.columns:
            df = df.merge(self.points[["point_id", "initial_state"]], on="point_id", how="left")
        dims = [c for c in (*_POINT_COORDS, *_XARRAY_DIMS[table]) if c in df.columns]
        frame = df.copy()
        for c in _WORD_AXES:
            if c in frame.columns:
                frame[c] = frame[c].astype(str)
        ds = frame.set_index(dims).to_xarray()
        ds = _exact_word_axes(ds, [c for c in _WORD_AXES if c in dims])
        for name, unit in self.units(table).items():
            if name in ds.variables:
                ds[name].attrs["units"] = unit
        ds.attrs["sweep"] = self.manifest.get("spec", {}).get("name", self.dir.name)
        ds.attrs["source"] = str(self.dir)
        ds.attrs["table"] = table
        return ds

    def point(self, **at) -> "Point":
        """One point of the run: its ``points`` row with its Poincaré section and spectrum.

        ``at`` names the point: words (``law``, ``direction``, ``initial_state``) exactly, the
        axes (``speed_rad_s``, ``clearance_um``, ``eccentricity_um``, ``mass_kg``) by the
        nearest value the run has, or ``point_id``. Whatever is left out must have one value
        at the point; otherwise the ``ValueError`` lists the values to choose from, as it does
        for an unknown name or word.
        """
        df = self.points
        known = ("point_id", *_POINT_COORDS)
        unknown = [k for k in at if k not in known or k not in df.columns]
        if unknown:
            names = [k for k in known if k in df.columns]
            raise ValueError(f"point() knows {', '.join(names)}; not {', '.join(unknown)}")
        rows = df
        for key, value in at.items():
            if key in AXES:
                gap = (rows[key] - float(value)).abs()
                rows = rows[gap == gap.min()]
                continue
            if key == "point_id":
                picked = rows[rows[key] == int(value)]
            else:
                picked = rows[rows[key].astype(str) == str(value)]
            if picked.empty:
                raise ValueError(f"no point with {key} = {value!r}; the run has {_values(rows[key])}")
            rows = picked
        if len(rows) != 1:
            open_keys = [k for k in _POINT_COORDS if k in rows.columns and rows[k].nunique() > 1]
            choices = "; ".join(f"{k}: {_values(rows[k])}" for k in open_keys)
            raise ValueError(f"{len(rows)} points match {at}: name {', '.join(open_keys)} too ({choices})")
        row = rows.iloc[0]
        pid = int(row["point_id"])

        def of(frame):
            return None if frame is None else frame[frame["point_id"] == pid].reset_index(drop=True)

        return Point(row=row, poincare=of(self.poincare), spectrum=of(self.spectra))

    def report(self, open_browser: bool = True) -> Path:
        """The run's ``report.html``, opened in the web browser unless ``open_browser=False``;
        its path. Every run writes one (with its figures when it has them); a directory without
        one is a ``FileNotFoundError`` that says how to write it."""
        page = self.dir / "report.html"
        if not page.is_file():
            raise FileNotFoundError(f"{page} does not exist; `sweep-gpu plot {self.dir}` writes it")
        if open_browser:
            import webbrowser

            webbrowser.open(page.resolve().as_uri())
        return page


#: The dimensions each table adds to a point's in :meth:`Result.to_xarray`.
_XARRAY_DIMS = {"points": (), "poincare": ("rev",), "spectra": ("coord", "order")}
#: The word-valued dimensions (picked by exact label).
_WORD_AXES = (*POINT_KEYS, "initial_state", "coord")


def _values(column) -> str:
    """The distinct values of a column, as an error lists them."""
    vals = sorted(set(column.astype(str) if column.dtype.kind not in "iuf" else column))
    shown = ", ".join(map(str, vals[:12]))
    return shown + (f", … ({len(vals)} in all)" if len(vals) > 12 else "")


def _exact_word_axes(ds, words):
    """``ds`` with the word dimensions ``words`` indexed by labels that ``.sel`` matches
    exactly, whatever ``method`` (``"nearest"``) it is given for the numeric dimensions: pandas
    cannot take the nearest of a string."""
    from xarray.indexes import PandasIndex

    class LabelIndex(PandasIndex):
        def sel(self, labels, method=None, tolerance=None):
            return super().sel(labels)

    for w in words:
        ds = ds.drop_indexes(w).set_xindex(w, LabelIndex)
    return ds


class Point(NamedTuple):
    """One point of a run (:meth:`Result.point`): its ``points`` row (a pandas Series), and its
    Poincaré samples and spectrum rows (DataFrames; ``None`` when the spec wrote no such
    table)."""

    row: Any
    poincare: Any
    spectrum: Any
