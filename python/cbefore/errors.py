"""The exception hierarchy of cbefore: every error the package raises on purpose is one of these.

The Rust core's typed errors are mapped onto these classes in one place (the bindings'
``errors.rs``); readers, the CLI and the daemon raise them too, so a caller can catch
``CbeforeError`` and know it never sees a bare traceback from bad input.
"""

from __future__ import annotations

__all__ = [
    "CbeforeError",
    "ConfigError",
    "InputError",
    "LogReadError",
    "ProfileError",
    "ReferencesOverlapError",
    "StateError",
    "TelemetryTooSlowError",
]


class CbeforeError(Exception):
    """Base class of every error cbefore raises deliberately."""


class ConfigError(CbeforeError, ValueError):
    """A configuration value, name or reference distribution is invalid (names the field)."""


class InputError(CbeforeError, ValueError):
    """Data handed to the monitor cannot be used (wrong motor count, bad timestamps, shapes)."""


class ProfileError(CbeforeError, ValueError):
    """A profile document is malformed, of an unknown version, or inconsistent."""


class ReferencesOverlapError(ConfigError):
    """A calibrated profile's nominal and LOC references overlap too much to tell nominal
    flight from LOC (the core's rule, ``Profile.check_separation``): the telemetry does not
    carry the indicator's critical slowing down (e.g. heavily low-pass-filtered rotor speeds).

    ``signal`` names the signal, ``nominal_in_loc`` the measured fraction of its nominal
    reference in the LOC range, ``limit`` the largest fraction allowed; ``hint`` the way out.
    """

    def __init__(
        self,
        message: str,
        signal: str = "",
        nominal_in_loc: float = float("nan"),
        limit: float = float("nan"),
        hint: str | None = None,
    ) -> None:
        self.message = message
        self.signal = signal
        self.nominal_in_loc = nominal_in_loc
        self.limit = limit
        self.hint = hint
        super().__init__(f"{message}; {hint}" if hint else message)

    def with_hint(self, hint: str) -> ReferencesOverlapError:
        """The same error with the remedy ``hint`` (e.g. the command's own options)."""
        return ReferencesOverlapError(
            self.message, self.signal, self.nominal_in_loc, self.limit, hint
        )


class StateError(CbeforeError, ValueError):
    """A serialised monitor state (pickle) cannot be restored."""


class LogReadError(CbeforeError):
    """A flight log cannot be read: missing, truncated, corrupt, or without rotor speeds."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class TelemetryTooSlowError(InputError):
    """Rotor-speed telemetry arrives slower than the profile's rate needs.

    Interpolating slow telemetry up to the monitor's rate drives AC1 to 1 by construction, so
    cbefore refuses it instead of raising false alarms.
    """

    def __init__(
        self, source: object, measured_hz: float, required_hz: float, hint: str | None = None
    ) -> None:
        self.source = str(source)
        self.measured_hz = measured_hz
        self.required_hz = required_hz
        self.hint = hint or "use a profile made for this rate"
        super().__init__(
            f"{self.source}: rotor-speed telemetry at {measured_hz:.1f} Hz is too slow; "
            f"the profile needs >= {required_hz:.1f} Hz; {self.hint}"
        )

    @property
    def suggested_rate_hz(self) -> int:
        """A whole rate to rescale a preset to for this telemetry (at least 1 Hz)."""
        return max(1, round(self.measured_hz))

    def with_hint(self, hint: str) -> TelemetryTooSlowError:
        """The same error with the remedy ``hint`` (e.g. the command's own ``--rate`` option)."""
        return TelemetryTooSlowError(self.source, self.measured_hz, self.required_hz, hint)
