<?xml version="1.0"?>
<!--
  ESC_TELEMETRY_1_TO_4 / 5_TO_8 / 9_TO_12 (ardupilotmega.xml).
  Copied verbatim from pymavlink 2.4.50's ardupilotmega.xml (MAVLink message definitions of
  mavlink/mavlink; licence: README.md and COPYING in this directory). Only the messages
  cbefore's tlog decoder needs; build.rs generates layouts and CRC_EXTRA from them.
-->
<mavlink>
  <messages>
    <message id="11030" name="ESC_TELEMETRY_1_TO_4">
      <description>ESC Telemetry Data for ESCs 1 to 4, matching data sent by BLHeli ESCs.</description>
      <field type="uint8_t[4]" name="temperature" units="degC">Temperature.</field>
      <field type="uint16_t[4]" name="voltage" units="cV">Voltage.</field>
      <field type="uint16_t[4]" name="current" units="cA">Current.</field>
      <field type="uint16_t[4]" name="totalcurrent" units="mAh">Total current.</field>
      <field type="uint16_t[4]" name="rpm" units="rpm">RPM (eRPM).</field>
      <field type="uint16_t[4]" name="count">count of telemetry packets received (wraps at 65535).</field>
    </message>
    <message id="11031" name="ESC_TELEMETRY_5_TO_8">
      <description>ESC Telemetry Data for ESCs 5 to 8, matching data sent by BLHeli ESCs.</description>
      <field type="uint8_t[4]" name="temperature" units="degC">Temperature.</field>
      <field type="uint16_t[4]" name="voltage" units="cV">Voltage.</field>
      <field type="uint16_t[4]" name="current" units="cA">Current.</field>
      <field type="uint16_t[4]" name="totalcurrent" units="mAh">Total current.</field>
      <field type="uint16_t[4]" name="rpm" units="rpm">RPM (eRPM).</field>
      <field type="uint16_t[4]" name="count">count of telemetry packets received (wraps at 65535).</field>
    </message>
    <message id="11032" name="ESC_TELEMETRY_9_TO_12">
      <description>ESC Telemetry Data for ESCs 9 to 12, matching data sent by BLHeli ESCs.</description>
      <field type="uint8_t[4]" name="temperature" units="degC">Temperature.</field>
      <field type="uint16_t[4]" name="voltage" units="cV">Voltage.</field>
      <field type="uint16_t[4]" name="current" units="cA">Current.</field>
      <field type="uint16_t[4]" name="totalcurrent" units="mAh">Total current.</field>
      <field type="uint16_t[4]" name="rpm" units="rpm">RPM (eRPM).</field>
      <field type="uint16_t[4]" name="count">count of telemetry packets received (wraps at 65535).</field>
    </message>
  </messages>
</mavlink>
