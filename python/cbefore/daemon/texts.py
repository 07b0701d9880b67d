"""What the daemon says: the STATUSTEXT of each state and the longer stderr notices.

STATUSTEXT texts fit the 50 characters of the MAVLink field and start with ``cbefore:``; each
comes with its MAV_SEVERITY and a de-duplication key (:mod:`cbefore.daemon.limiter`). The
notices go to stderr (the journal) and may be long: they say what to do.
"""

from __future__ import annotations

import math

from cbefore import mavlink_ids as mav

__all__ = [
    "OSCILLATION_TEXT",
    "no_esc_notice",
    "rate_notice",
    "refused_notice",
    "repeat_message",
    "state_message",
]


def _fmt_hz(x: float | None) -> str:
    return "?" if x is None else f"{x:.0f}"


#: The STATUSTEXT (severity, text) of a state's reason, where the reason changes what is said.
#: Every core reason (``cbefore.REASON_NAMES``) that a state can carry has its own true text;
#: ``link_lost`` and ``no_telemetry`` are the daemon's own reasons. Texts are <= 50 characters;
#: the severity is a MAV_SEVERITY name, resolved on use (importing must not load the dialect).
_REASON_TEXTS: dict[str, tuple[str, str]] = {
    "gap": ("NOTICE", "cbefore: degraded: telemetry gap"),
    "link_lost": ("NOTICE", "cbefore: degraded: link lost"),
    "no_telemetry": ("WARNING", "cbefore: no ESC telemetry, waiting"),
    "invalid_input": ("WARNING", "cbefore: rpm unusable (<0/NaN): NOT monitored"),
    "non_finite_input": ("NOTICE", "cbefore: degraded: non-finite rpm"),
    "flat_signal": ("NOTICE", "cbefore: degraded: flat/quantised rpm"),
    "detector_lost": ("NOTICE", "cbefore: degraded: detector has no output"),
    "rotors_stopped": (
        "WARNING",
        "cbefore: rotors stopped while armed: NOT monitored",
    ),
}
_WARMING_UP_TEXTS = {
    "flat_signal": "cbefore: warming up (flat/quantised rpm)",
    "non_finite_input": "cbefore: warming up (non-finite rpm)",
}
_INACTIVE_TEXTS = {
    "disarmed": "cbefore: inactive (disarmed)",
    "idle": "cbefore: inactive (idle)",
    "settling": "cbefore: inactive (settling)",
    "no_data": "cbefore: inactive (no data yet)",
}


#: The STATUSTEXT of the bounded-oscillation advisory: motors saturated in a sustained limit
#: cycle, attitude bounded; most often a rate gain set too high.
OSCILLATION_TEXT = "cbefore: bounded oscillation: check rate gains"


def _severity(name: str) -> int:
    return int(getattr(mav, f"MAV_SEVERITY_{name}"))


def state_message(
    state: str,
    reason: str | None = None,
    dt_loc_s: float | None = None,
    measured_hz: float | None = None,
    required_hz: float | None = None,
) -> tuple[int, str, str]:
    """(severity, text, de-duplication key) of the STATUSTEXT announcing ``state`` with its
    ``reason`` (a core reason name, the daemon's ``link_lost``/``no_telemetry``, or None)."""
    if state == "loc":
        return mav.MAV_SEVERITY_CRITICAL, "cbefore: LOC now", "loc"
    if state == "forecast":
        dt = f"{dt_loc_s:.2f}s" if dt_loc_s is not None and math.isfinite(dt_loc_s) else "?"
        return mav.MAV_SEVERITY_WARNING, f"cbefore: LOC in {dt}", "forecast"
    if state == "oscillation":  # an advisory, not a LOC warning (docs/algorithm.md section 14)
        return mav.MAV_SEVERITY_WARNING, OSCILLATION_TEXT, "oscillation"
    if reason == "rotors_stopped":  # warming_up or degraded: either way not monitored
        sev, text = _REASON_TEXTS[reason]
        return _severity(sev), text, "rotors_stopped"
    if state == "degraded":
        if reason == "too_slow":
            text = f"cbefore: ESC {_fmt_hz(measured_hz)}Hz < {_fmt_hz(required_hz)}Hz needed"
            return mav.MAV_SEVERITY_WARNING, text, "degraded:too_slow"
        sev, text = _REASON_TEXTS.get(reason or "", ("NOTICE", f"cbefore: degraded: {reason}"[:50]))
        return _severity(sev), text, f"degraded:{reason}"
    if state == "warming_up":
        return (
            mav.MAV_SEVERITY_INFO,
            _WARMING_UP_TEXTS.get(reason or "", "cbefore: warming up"),
            state,
        )
    if state == "inactive":
        text = _INACTIVE_TEXTS.get(reason or "", "cbefore: inactive")
        return mav.MAV_SEVERITY_INFO, text, state
    texts = {"nominal": "cbefore: nominal", "waiting": "cbefore: waiting for autopilot"}
    return mav.MAV_SEVERITY_INFO, texts.get(state, f"cbefore: {state}"), state


def repeat_message(state: str, since_s: float, dt_loc_s: float | None) -> tuple[int, str, str]:
    """The STATUSTEXT repeating a warning that lasts (:class:`cbefore.daemon.shown.Repeater`):
    a LOC, oscillation or rotors-stopped spell says for how long, a forecast its current time
    to LOC."""
    if state == "forecast":
        return state_message(state, None, dt_loc_s)
    if state == "loc":
        return mav.MAV_SEVERITY_CRITICAL, f"cbefore: LOC for {since_s:.0f}s", "loc"
    if state == "oscillation":
        text = f"cbefore: oscillating {since_s:.0f}s, bounded: check gains"
        return mav.MAV_SEVERITY_WARNING, text, "oscillation"
    return (
        mav.MAV_SEVERITY_WARNING,
        f"cbefore: rotors 0 armed {since_s:.0f}s: NOT monitored",
        "rotors_stopped",
    )


def rate_notice(limiting_hz: float, required_hz: float, measured_hz: float | None) -> str:
    """The stderr notice of a too-slow ESC stream: ``limiting_hz`` is the rate that tripped the
    check, ``measured_hz`` the stream's rate over 1 s (None before a second has passed)."""
    if measured_hz is None or measured_hz < required_hz:  # the stream's own rate is too slow
        rate = limiting_hz if measured_hz is None else measured_hz
        return (
            f"ESC telemetry arrives at {rate:.1f} Hz, too slow: the profile needs "
            f">= {required_hz:.1f} Hz and cbefore never upsamples (that would fake critical "
            "slowing down). Raise the ESC telemetry rate on the autopilot or use a "
            f"profile made for this rate (e.g. --preset ... --rate {rate:.0f})."
        )
    # a drop caught by the short window while the 1 s rate is still fine
    return (
        f"ESC telemetry rate dropped ({limiting_hz:.1f} Hz over the last moment, the profile "
        f"needs >= {required_hz:.1f} Hz): not monitored until the rate is back (cbefore "
        "never upsamples: that would fake critical slowing down)."
    )


def no_esc_notice(sysid: int, kind: str, esc_names: list[str], waited_s: float) -> str:
    """The stderr notice of an autopilot that sends no ESC telemetry, with the parameters to
    look at on its firmware ``kind`` (``px4``, ``ardupilot``, ``generic``)."""
    hint = (
        "PX4: enable DShot telemetry (DSHOT_TEL_CFG / DSHOT_BIDIR_EN)"
        if kind == "px4"
        else "ArduPilot: enable ESC telemetry (SERVO_BLH_* / SERVO_DSHOT_ESC, bidirectional DShot)"
    )
    return (
        f"no ESC telemetry ({', '.join(esc_names)}) from autopilot {sysid} after "
        f"{waited_s:.0f} s; {hint}; still waiting and re-requesting"
    )


def refused_notice(message: str | None, result: int) -> str:
    """The stderr notice of a stream request the autopilot refused (MAV_RESULT ``result``)."""
    answer = mav.enum_name("MAV_RESULT", result) or str(result)
    return (
        f"autopilot answered SET_MESSAGE_INTERVAL({message}) with {answer}; the stream may not come"
    )
