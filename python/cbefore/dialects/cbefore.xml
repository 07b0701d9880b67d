<?xml version="1.0"?>
<!--
  cbefore's MAVLink dialect: ArduPilot's ardupilotmega (which includes common, standard and
  minimal) plus the messages cbefore reads that the installed pymavlink's copy of common.xml may
  lack. The pymavlink release on PyPI (2.4.x) has no ESC_STATUS (#291) in any dialect, so PX4's
  rotor-speed stream decodes as UNKNOWN_291 without this file.

  cbefore.sources.mavlink.load_dialect() generates the Python module from this file with
  pymavlink's own generator (mavgen) into a per-user cache directory; a message below that the
  included files already define is dropped at generation time (newer pymavlink releases).
  The ESC_STATUS definition is copied verbatim (fields, types, order) from mavlink/mavlink
  message_definitions/v1.0/common.xml, so its CRC_EXTRA matches PX4's.
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <messages>
    <message id="291" name="ESC_STATUS">
      <description>ESC information for higher rate streaming. Recommended streaming rate is ~10 Hz. Information that changes more slowly is sent in ESC_INFO. It should typically only be streamed on high-bandwidth links (i.e. to a companion computer).</description>
      <field type="uint8_t" name="index" instance="true">Index of the first ESC in this message. minValue = 0, maxValue = 60, increment = 4.</field>
      <field type="uint64_t" name="time_usec" units="us">Timestamp (UNIX Epoch time or time since system boot). The receiving end can infer timestamp format (since 1.1.1970 or since system boot) by checking for the magnitude of the number.</field>
      <field type="int32_t[4]" name="rpm" units="rpm">Reported motor RPM from each ESC (negative for reverse rotation).</field>
      <field type="float[4]" name="voltage" units="V">Voltage measured from each ESC.</field>
      <field type="float[4]" name="current" units="A">Current measured from each ESC.</field>
    </message>
  </messages>
</mavlink>
