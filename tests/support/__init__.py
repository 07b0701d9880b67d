"""Helpers of the test suite, not tests: what the test modules (and some benches) drive.

* :mod:`support.fake_autopilot`: a PX4- or ArduPilot-style autopilot streaming simulated flights
  over UDP/TCP with pymavlink;
* :mod:`support.frames`: MAVLink frame boundaries and rotor-speed stamps, for the proxies;
* :mod:`support.fault_proxy`, :mod:`support.stream_proxy`: impairing UDP and byte-stream proxies;
* :mod:`support.harness`: the real ``cbefore monitor`` as a subprocess, its event log, waits;
* :mod:`support.sitl`: the real ArduCopter and PX4 SITL in a fresh folder, and a ground station;
* :mod:`support.tcp_bridge`: a router-style bridge connecting to two TCP ends;
* :mod:`support.core_messages`: real pymavlink messages to drive the daemon core in-process;
* :mod:`support.flights`: the calibrated test profile and the flights the daemon tests stream;
* :mod:`support.plain_chain`: an independent per-sample numpy/scipy C-BeFore chain;
* :mod:`support.tlog_reference`: the pure-pymavlink tlog reader as it was before the Rust decoder,
  frozen as a reference for it.

The test modules import them as ``support.<module>`` (pytest puts ``tests/`` on ``sys.path``;
benches insert it themselves).
"""
