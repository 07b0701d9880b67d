"""DataFlash ``ESC`` instances -> motor-ordered rotor-speed rows (rules in :mod:`.dataflash`).

:func:`motor_outputs` maps ESC instances (0-based servo outputs) to ArduPilot motor numbers
with the ``SERVOn_FUNCTION`` parameters; :class:`RowAssembler` turns the per-instance reports,
which are separate messages with their own time, into rows without interpolating.
"""

from __future__ import annotations

__all__ = ["RowAssembler", "motor_number", "motor_outputs"]


def motor_number(function: int) -> int | None:
    """ArduPilot motor number (1-based) of a ``SERVOn_FUNCTION`` value, or None (not a motor).

    33..40 are Motor1..Motor8, 82..85 Motor9..Motor12 (SRV_Channel function table).
    """
    if 33 <= function <= 40:
        return function - 32
    if 82 <= function <= 85:
        return function - 73
    return None


def motor_outputs(params: dict[str, float], instances: list[int]) -> list[int]:
    """The ESC instances that drive motors, in motor-number order.

    Without any ``SERVOn_FUNCTION`` parameter in the log, every instance in instance order.
    """
    if not any(k.startswith("SERVO") and k.endswith("_FUNCTION") for k in params):
        return list(instances)
    numbered = []
    for inst in instances:
        f = params.get(f"SERVO{inst + 1}_FUNCTION")
        num = motor_number(int(f)) if f is not None else None
        if num is not None:
            numbered.append((num, inst))
    return [inst for _, inst in sorted(numbered)]


class RowAssembler:
    """Rows of the latest report of every motor, one row per complete set of new reports."""

    def __init__(self, outputs: list[int]) -> None:
        self._col = {inst: k for k, inst in enumerate(outputs)}
        self._n = len(outputs)
        self._t: list[int | None] = [None] * self._n
        self._v = [0.0] * self._n
        self._fresh = 0
        self.t_us: list[int] = []
        self.rpm: list[float] = []
        self.superseded = 0
        self.max_spread_us = 0

    def feed(self, t_us: int, instance: int, rpm: float) -> None:
        """One ESC report; completes a row when every motor has a new report."""
        k = self._col.get(instance)
        if k is None:
            return
        if self._t[k] is None:
            self._fresh += 1
        else:
            self.superseded += 1
        self._t[k] = t_us
        self._v[k] = rpm
        if self._fresh == self._n:
            times = [t for t in self._t if t is not None]
            self.t_us.append(max(times))
            self.max_spread_us = max(self.max_spread_us, max(times) - min(times))
            self.rpm.extend(self._v)
            self._t = [None] * self._n
            self._fresh = 0
