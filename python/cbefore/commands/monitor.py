"""``cbefore monitor``: run the monitor live on a companion computer, next to the autopilot.

Connects to the autopilot over MAVLink (pymavlink connection strings), waits for its HEARTBEAT
(PX4 or ArduPilot multirotor), requests the ESC telemetry the profile needs with
MAV_CMD_SET_MESSAGE_INTERVAL (PX4: ESC_STATUS #291; ArduPilot: ESC_TELEMETRY_1_TO_4 #11030, plus
ATTITUDE for its clock), feeds the rotor speeds on the autopilot's clock to the monitor and
publishes the result as MAVLink component 191 (MAV_COMP_ID_ONBOARD_COMPUTER) with the
autopilot's system id:

  HEARTBEAT 1 Hz      system_status BOOT (waiting), STANDBY (inactive, warming up),
                      ACTIVE (nominal, forecast, LOC), CRITICAL (degraded); custom_mode = the
                      state's fixed wire code
  STATUSTEXT          on state changes: LOC CRITICAL, forecast WARNING ("cbefore: LOC in
                      0.42s"), too slow / no telemetry WARNING, gap / link lost NOTICE, others
                      INFO; rate-limited and de-duplicated
  NAMED_VALUE_FLOAT   10 Hz: cbf_dtloc (s, -1 = none), cbf_p (largest window probability),
                      cbf_state (state code)
  --events FILE       one JSON line per state change (flushed per line)

Connection strings: udpin:127.0.0.1:14550 (default; a bare port or empty host also binds
loopback, 0.0.0.0 only when given and then with a warning), udpout:HOST:PORT, tcp:HOST:PORT
(reconnects with backoff), tcpin:HOST:PORT, /dev/ttyACM0,921600 (serial device and baud).

Telemetry slower than the profile needs is reported (stderr and STATUSTEXT, state degraded) and
never upsampled; use --rate HZ with --preset for a slower link. SIGINT/SIGTERM flush the event
log and exit 0. See docs/deployment.md.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path
from typing import Any

import cbefore
from cbefore.daemon.config import DaemonConfig, DaemonConfigError
from cbefore.daemon.link import DEFAULT_CONNECT, UDP_RCVBUF_BYTES, parse_connect
from cbefore.daemon.protect import ProtectConfig
from cbefore.daemon.runner import RunnerOptions, run_daemon
from cbefore.errors import ConfigError
from cbefore.profiles import profile_from_args

__all__ = ["build_options", "load_signing_key", "register", "run"]


def register(subparsers: Any) -> None:
    """Adds the ``monitor`` command to the CLI's subparsers."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "monitor",
        help="live daemon: read ESC telemetry over MAVLink, publish LOC warnings",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--connect",
        metavar="URL",
        default=DEFAULT_CONNECT,
        help=f"pymavlink connection string (default {DEFAULT_CONNECT})",
    )
    p.add_argument("--baud", type=int, default=921600, help="serial baud rate (default 921600)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--profile", metavar="FILE", help="profile JSON (cbefore calibrate)")
    src.add_argument("--preset", help=f"built-in preset ({', '.join(cbefore.PRESETS)})")
    p.add_argument(
        "--layout",
        help="motor layout naming the autopilot's ESC order (required with --preset); "
        f"built-in: {', '.join(cbefore.BUILTIN_LAYOUTS)}",
    )
    p.add_argument(
        "--rate",
        metavar="HZ",
        help="with --preset: rescale its windows to HZ (keeping durations); the default keeps "
        "the preset's rate and reports slower telemetry as too slow",
    )
    p.add_argument("--idle-rpm", type=float, help="with --preset: idle speed of the gate, RPM")
    p.add_argument("--events", metavar="OUT.jsonl", help="append one JSON line per state change")
    p.add_argument(
        "--target-system",
        type=int,
        metavar="ID",
        help="monitor only this autopilot system id (default: the first multirotor autopilot "
        "heard); traffic from other system ids is ignored either way",
    )
    p.add_argument(
        "--source-system",
        type=int,
        metavar="ID",
        help="system id of what the daemon sends (default: the autopilot's)",
    )
    key = p.add_mutually_exclusive_group()
    key.add_argument(
        "--signing-key",
        metavar="HEX",
        help="sign what the daemon sends (MAVLink 2 signing) with this 32-byte key, 64 hex "
        "digits (visible in the process list: prefer --signing-key-file)",
    )
    key.add_argument(
        "--signing-key-file",
        metavar="FILE",
        help="file holding the signing key (64 hex digits, or 32 raw bytes)",
    )
    p.add_argument("--signing-link-id", type=int, default=0, help="signing link id (0-255)")
    p.add_argument(
        "--require-signed",
        action="store_true",
        help="with a signing key: also verify incoming traffic, dropping every message not "
        "signed with the key (default: incoming traffic is not verified)",
    )
    p.add_argument(
        "--attitude-rate",
        type=float,
        default=50.0,
        metavar="HZ",
        help="ATTITUDE rate requested from PX4 (ArduPilot: the ESC rate, its clock source)",
    )
    p.add_argument(
        "--tick-ms",
        type=float,
        default=10.0,
        help="gap timer period, ms (default 10: a telemetry gap is degraded within ~60 ms)",
    )
    p.add_argument(
        "--link-timeout",
        type=float,
        default=3.0,
        metavar="S",
        help="no traffic from the autopilot for S seconds = link lost (default 3)",
    )
    p.add_argument(
        "--udp-rcvbuf",
        type=int,
        default=UDP_RCVBUF_BYTES,
        metavar="BYTES",
        help="UDP receive buffer to ask the kernel for (default 4 MiB, ~8 s of 500 Hz "
        "telemetry: a CPU stall queues datagrams instead of dropping them; capped by "
        "net.core.rmem_max)",
    )
    p.add_argument(
        "--max-runtime", type=float, metavar="S", help="stop after S seconds (tests, benchmarks)"
    )
    prot = p.add_argument_group(
        "protection (opt-in; read docs/deployment.md 'Protection' first: it changes the vehicle)"
    )
    prot.add_argument(
        "--protect",
        metavar="revert|mode:NAME",
        help="on a LOC forecast soon after a rate-controller parameter change: revert the "
        "changed parameters to their known-good values (PARAM_SET, echo checked), or switch "
        "to mode NAME (MAV_CMD_DO_SET_MODE, COMMAND_ACK checked; e.g. mode:ALT_HOLD, "
        "mode:LAND). One action per episode. Off by default",
    )
    prot.add_argument(
        "--protect-window-s",
        type=float,
        default=10.0,
        metavar="T",
        help="act only on a forecast within T s of an allowlisted parameter change (default 10)",
    )
    prot.add_argument(
        "--protect-params",
        metavar="LIST",
        help="comma-separated allowlist (names or fnmatch patterns; default ArduPilot "
        "ATC_RAT_RLL/PIT/YAW_P/I/D/FF/FLTE/FLTD/FLTT and INS_GYRO_FILTER, PX4 "
        "MC_ROLLRATE/PITCHRATE/YAWRATE_P/I/D/FF/K)",
    )
    prot.add_argument(
        "--protect-early-p",
        type=float,
        metavar="P",
        help="also act within the window as soon as the largest detector-window probability "
        "reaches P (below the profile's threshold: earlier than the forecast, and more "
        "false actions after a benign change; docs/results/sitl_protect.md)",
    )
    prot.add_argument(
        "--protect-good-s",
        type=float,
        default=5.0,
        metavar="N",
        help="values flown nominally for N s are known good; an episode ends after N s "
        "nominal (default 5)",
    )
    p.set_defaults(func=run)


_HEX64 = re.compile(r"^[0-9a-fA-F]{64}$")


def load_signing_key(hex_key: str | None, key_file: str | None) -> bytes | None:
    """The 32-byte signing key from ``--signing-key`` or ``--signing-key-file``."""
    if hex_key is not None:
        if not _HEX64.match(hex_key.strip()):
            raise ConfigError("--signing-key must be 64 hex digits (32 bytes)")
        return bytes.fromhex(hex_key.strip())
    if key_file is not None:
        try:
            with Path(key_file).open("rb") as fh:
                raw = fh.read(257)  # a key is 32 bytes or 64 hex digits: never read more
        except OSError as e:
            raise ConfigError(f"--signing-key-file {key_file}: {e.strerror}") from e
        text = raw.strip()
        if _HEX64.match(text.decode("ascii", "replace")):
            return bytes.fromhex(text.decode("ascii"))
        if len(raw) == 32:
            return raw
        raise ConfigError(f"--signing-key-file {key_file}: expected 64 hex digits or 32 raw bytes")
    return None


#: DaemonConfig / RunnerOptions field -> the option that sets it (for error messages).
_OPTION_OF = {
    "target_system": "--target-system",
    "tick_s": "--tick-ms",
    "attitude_hz": "--attitude-rate",
    "link_timeout_s": "--link-timeout",
    "source_system": "--source-system",
    "signing_link_id": "--signing-link-id",
    "require_signed": "--require-signed",
    "udp_rcvbuf": "--udp-rcvbuf",
    "max_runtime_s": "--max-runtime",
}


def _protect_config(args: argparse.Namespace) -> ProtectConfig | None:
    if args.protect is None:
        return None
    params = None
    if args.protect_params is not None:
        params = tuple(n.strip() for n in args.protect_params.split(",") if n.strip())
    return ProtectConfig.parse(
        args.protect,
        window_s=args.protect_window_s,
        good_after_s=args.protect_good_s,
        params=params,
        early_p=args.protect_early_p,
    )


def build_options(args: argparse.Namespace) -> RunnerOptions:
    """Runner options from parsed arguments; the checks are :class:`DaemonConfig`'s and
    :class:`RunnerOptions`'s, their errors name the option."""
    spec = parse_connect(args.connect, args.baud)
    key = load_signing_key(args.signing_key, args.signing_key_file)
    try:
        cfg = DaemonConfig(
            target_system=args.target_system,
            tick_s=args.tick_ms / 1000.0,
            attitude_hz=args.attitude_rate,
            link_timeout_s=args.link_timeout,
            announce_before_vehicle=spec.kind == "udpout",
            protect=_protect_config(args),
        )
        return RunnerOptions(
            spec=spec,
            events=args.events,
            source_system=args.source_system,
            signing_key=key,
            signing_link_id=args.signing_link_id,
            require_signed=args.require_signed,
            config=cfg,
            max_runtime_s=args.max_runtime,
            udp_rcvbuf=args.udp_rcvbuf,
        )
    except DaemonConfigError as e:
        option = _OPTION_OF.get(e.field)
        raise ConfigError(f"{option}: {e}" if option else str(e)) from e


def run(args: argparse.Namespace) -> int:
    """Entry point of ``cbefore monitor``."""
    profile = profile_from_args(args)
    opts = build_options(args)
    return run_daemon(profile, opts)
