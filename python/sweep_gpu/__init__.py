"""sweep-gpu from Python: sweeps of a rigid rotor on nonlinear ball bearings (Hertz vs cubic
contact) run by the same engine as the ``sweep-gpu`` command line, with the results as pandas
DataFrames read from the run's Parquet files through Arrow.

>>> import sweep_gpu
>>> res = sweep_gpu.run("sweeps/quick.toml", backend="cpu")
>>> res.points[["speed_rad_s", "clearance_um", "x_half_p2p_um"]].head()
>>> ds = res.to_xarray()          # a Dataset over the swept axes, units in attrs
>>> p = res.point(law="hertz", speed_rad_s=500, clearance_um=20)   # its row, section and spectrum

Errors in a spec raise :class:`SpecError` (a ``ValueError``) with the command line's message.
"""

from ._native import SpecError, SweepError, __version__
from ._run import Point, Result, check, run
from ._tools import Trace, static, trace

__all__ = ["Point", "Result", "SpecError", "SweepError", "Trace", "__version__", "check", "run", "static", "trace"]
