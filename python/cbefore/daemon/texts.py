"""What the daemon says: the STATUSTEXT of each state and the longer stderr notices.

STATUSTEXT texts fit the 50 characters of the MAVLink field and start with ``cbefore:``; each
comes with its MAV_SEVERITY and a de-duplication key (:mod:`cbefore.daemon.limiter`). The
notices go to stderr (the journal) and may be long: they say what to do.
"""

from __future__ import annotations

import math

from cbefore import mavlink_ids as mav

__all__ = ["no_esc_notice", "rate_notice", "refused_notice", "state_message"]


def _fmt_hz(x: float | None) -> str:
    return "?" if x is None else f"{x:.0f}"


def state_message(
    state: str,
    reason: str | None = None,
    dt_loc_s: float | None = None,
    measured_hz: float | None = None,
    required_hz: float | None = None,
) -> tuple[int, str, str]:
    """(severity, text, de-duplication key) of the STATUSTEXT announcing ``state``."""
    if state == "loc":
        return mav.MAV_SEVERITY_CRITICAL, "cbefore: LOC now", "loc"
    if state == "forecast":
        dt = f"{dt_loc_s:.2f}s" if dt_loc_s is not None and math.isfinite(dt_loc_s) else "?"
        return mav.MAV_SEVERITY_WARNING, f"cbefore: LOC in {dt}", "forecast"
    if state == "degraded":
        if reason == "too_slow":
            text = f"cbefore: ESC {_fmt_hz(measured_hz)}Hz < {_fmt_hz(required_hz)}Hz needed"
            return mav.MAV_SEVERITY_WARNING, text, "degraded:too_slow"
        if reason == "no_telemetry":
            text = "cbefore: no ESC telemetry, waiting"
            return mav.MAV_SEVERITY_WARNING, text, "degraded:no_telemetry"
        if reason == "link_lost":
            return mav.MAV_SEVERITY_NOTICE, "cbefore: degraded: link lost", "degraded:link_lost"
        return mav.MAV_SEVERITY_NOTICE, "cbefore: degraded: telemetry gap", f"degraded:{reason}"
    texts = {
        "nominal": "cbefore: nominal",
        "warming_up": "cbefore: warming up",
        "inactive": "cbefore: inactive (idle/disarmed)",
        "waiting": "cbefore: waiting for autopilot",
    }
    return mav.MAV_SEVERITY_INFO, texts.get(state, f"cbefore: {state}"), state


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
