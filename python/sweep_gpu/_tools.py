"""``trace`` and ``static``: one trajectory per law (the data behind the paper's time histories,
orbits and spectra) and the static equilibria, as numpy arrays and a DataFrame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Union

import numpy as np

from . import _native
from ._run import SpecLike, _spec_text

#: The columns of :attr:`Trace.samples`, with their units in the names.
TRACE_COLUMNS = ("t_s", "x_um", "y_um", "vx_mm_s", "vy_mm_s")


@dataclass(frozen=True)
class Trace:
    """One law's recorded steady state: ``t_s`` (s from the start of the recording), ``x_um``,
    ``y_um`` (shaft centre, µm, y downward), ``vx_mm_s``, ``vy_mm_s`` (mm/s), one sample per
    integration step; ``steps_per_rev`` is the step count actually used."""

    law: str
    speed_rad_s: float
    steps_per_rev: int
    samples: np.ndarray

    @property
    def t_s(self) -> np.ndarray:
        return self.samples[:, 0]

    @property
    def x_um(self) -> np.ndarray:
        return self.samples[:, 1]

    @property
    def y_um(self) -> np.ndarray:
        return self.samples[:, 2]

    @property
    def vx_mm_s(self) -> np.ndarray:
        return self.samples[:, 3]

    @property
    def vy_mm_s(self) -> np.ndarray:
        return self.samples[:, 4]

    def half_peak_to_peak_um(self) -> tuple[float, float]:
        """Half peak-to-peak of x and y over the recording, µm."""
        return tuple(float(np.ptp(c) / 2) for c in (self.x_um, self.y_um))


def trace(
    speed_rad_s: float,
    law: str = "both",
    mass_kg: float = 500.0,
    damping_n_s_per_m: float = 5000.0,
    eccentricity_um: float = 20.0,
    clearance_um: float = 20.0,
    steps_per_rev: int = 256,
    transient_revs: int = 300,
    record_revs: int = 20,
) -> Dict[str, Trace]:
    """``sweep-gpu trace`` at one speed on the SKF 6312 rotor (same defaults), without files:
    a dict from law name (``hertz``, ``cubic``) to its :class:`Trace`. The GIL is released while
    integrating."""
    traced = _native.trace(
        law,
        float(speed_rad_s),
        float(mass_kg),
        float(damping_n_s_per_m),
        float(eccentricity_um),
        float(clearance_um),
        int(steps_per_rev),
        int(transient_revs),
        int(record_revs),
    )
    return {
        name: Trace(name, float(speed_rad_s), int(steps), np.asarray(samples))
        for name, (steps, samples) in traced.items()
    }


def static(
    spec: Optional[SpecLike] = None,
    mass_kg: Union[float, Sequence[float]] = 500.0,
    clearance_um: Union[float, Sequence[float]] = 20.0,
    law: str = "both",
    gravity_m_s2: float = 9.81,
):
    """``sweep-gpu static``: the static equilibrium of every (law, mass, clearance) case, as a
    pandas DataFrame with the columns of ``static --csv`` (units in the names; NaN where a case
    has no equilibrium). With ``spec`` the bearing, laws, masses and clearances come from it."""
    import pandas as pd

    def listed(v):
        return [float(x) for x in (v if isinstance(v, (list, tuple, np.ndarray)) else [v])]

    text = label = None
    if spec is not None:
        text, label, _ = _spec_text(spec)
    columns, rows = _native.static_cases(law, listed(mass_kg), listed(clearance_um), float(gravity_m_s2), text, label)
    frame = pd.DataFrame(rows, columns=columns)
    frame["law"] = frame["law"].astype("category")
    return frame
