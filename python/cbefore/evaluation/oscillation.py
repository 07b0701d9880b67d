"""The bounded-oscillation advisory in an evaluation: its own outcome, never a LOC warning.

The core replaces ``nominal``, ``forecast`` and ``loc`` by the ``oscillation`` state while a
sustained motor-saturated oscillation keeps the attitude bounded (docs/algorithm.md section 14),
and issues no time to LOC then, so :func:`cbefore.evaluation.baselines.cascade_warnings` (onsets
of a finite ``dt_loc_s``) does not count it. What it does count, honestly: a LOC warning that
started *before* the advisory took over is a LOC warning (a SysID FP on a nominal flight), even
when it then turned into the advisory. :func:`advisories` says how many did, so the table can
give the SysID FP count both ways (``SysID FP`` counts them, ``SysID FP excl. re-classified``
does not).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from cbefore._core import STATE_CODES
from cbefore.stream import MonitorColumns, onsets

__all__ = ["Advisories", "advisories"]

FloatArray = npt.NDArray[np.float64]

_OSCILLATION = STATE_CODES["oscillation"]


@dataclass(frozen=True)
class Advisories:
    """The advisory's episodes on one flight."""

    #: Times at which an advisory starts (log ``t_s`` clock).
    t_onset: FloatArray
    #: LOC-warning episodes that turned directly into the advisory (re-classified warnings).
    reclassified: int

    @property
    def count(self) -> int:
        """Number of advisory episodes."""
        return int(self.t_onset.size)


def advisories(res: MonitorColumns) -> Advisories:
    """The advisory episodes of a run and the LOC warnings that ran straight into one."""
    state = np.asarray(res.state)
    osc = state == _OSCILLATION
    idx = onsets(osc)
    warning = np.isfinite(np.asarray(res.dt_loc_s))
    prev = idx[idx > 0] - 1
    return Advisories(
        t_onset=np.asarray(res.t)[idx], reclassified=int(np.count_nonzero(warning[prev]))
    )
