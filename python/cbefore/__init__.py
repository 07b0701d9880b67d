"""cbefore: streaming C-BeFore monitor that warns a multirotor of controller-induced loss of
control before it happens.

The computation lives in the Rust core (``cbefore._core``); this package adds log readers,
the simulator, the CLI and the daemon. Start with :class:`Monitor`::

    import cbefore
    m = cbefore.Monitor.from_preset("cinego", layout="betaflight-quadx", nominal=samples)
    res = m.run(rpm)            # (N, 4) array -> numpy columns
"""

from __future__ import annotations

from cbefore._core import (
    AR2_LOC_DAMPING_RATIO,
    AR2_LOC_MODE_HZ,
    AR2_STATUS_NAMES,
    BUILTIN_LAYOUTS,
    INDICATOR_KINDS,
    MAX_NOMINAL_IN_LOC,
    PRESETS,
    PROFILE_VERSION,
    REASON_CODES,
    REASON_NAMES,
    SIGNAL_NAMES,
    STATE_CODES,
    STATE_NAMES,
    Ar2Result,
    LogVerdict,
    Monitor,
    MotorLayout,
    Profile,
    Reference,
    RunResult,
    StepResult,
    StreamMonitor,
    __version__,
    ews,
    rolling_ac1,
    rolling_ar2,
    rolling_detrend,
    rotor_speed_differences,
    wasserstein_distance,
)
from cbefore.errors import (
    CbeforeError,
    ConfigError,
    InputError,
    LogReadError,
    ProfileError,
    ReferencesOverlapError,
    StateError,
    TelemetryTooSlowError,
)

__all__ = [
    "AR2_LOC_DAMPING_RATIO",
    "AR2_LOC_MODE_HZ",
    "AR2_STATUS_NAMES",
    "BUILTIN_LAYOUTS",
    "INDICATOR_KINDS",
    "MAX_NOMINAL_IN_LOC",
    "PRESETS",
    "PROFILE_VERSION",
    "REASON_CODES",
    "REASON_NAMES",
    "SIGNAL_NAMES",
    "STATE_CODES",
    "STATE_NAMES",
    "Ar2Result",
    "CbeforeError",
    "ConfigError",
    "InputError",
    "LogReadError",
    "LogVerdict",
    "Monitor",
    "MotorLayout",
    "Profile",
    "ProfileError",
    "Reference",
    "ReferencesOverlapError",
    "RunResult",
    "StateError",
    "StepResult",
    "StreamMonitor",
    "TelemetryTooSlowError",
    "__version__",
    "ews",
    "rolling_ac1",
    "rolling_ar2",
    "rolling_detrend",
    "rotor_speed_differences",
    "wasserstein_distance",
]
