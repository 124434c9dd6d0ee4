<?xml version="1.0"?>
<!--
  conex-jsb MAVLink dialect: the slung CONEX container's measured quantities
  (see docs/model.md). Message ids 43100-43119 are reserved for this
  dialect; they are clear of every dialect bundled with pymavlink (a test checks).
  Field names carry their unit as the project's column names do (phi_deg, T1_lb).
  Regenerate the committed module with:  python -m conex_jsb.telemetry.mavlink.generate
-->
<mavlink>
  <include>common.xml</include>
  <version>1</version>
  <dialect>0</dialect>
  <enums>
    <enum name="CONEX_CABLE_SLACK" bitmask="true">
      <description>Which cables are slack (tension at or below the slack threshold).</description>
      <entry value="1" name="CONEX_CABLE_SLACK_T1"><description>Cable 1, rear-left.</description></entry>
      <entry value="2" name="CONEX_CABLE_SLACK_T2"><description>Cable 2, rear-right.</description></entry>
      <entry value="4" name="CONEX_CABLE_SLACK_T3"><description>Cable 3, front-right.</description></entry>
      <entry value="8" name="CONEX_CABLE_SLACK_T4"><description>Cable 4, front-left.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="43100" name="CONEX_LOAD_STATE">
      <description>Rigid-body state of the slung load: attitude (3-2-1 Euler of L relative to E), body rates, c.g. position in E, inertial velocity in L, airspeed.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulation time since the run started.</field>
      <field type="float" name="phi_deg" units="deg">Load roll angle.</field>
      <field type="float" name="theta_deg" units="deg">Load pitch angle.</field>
      <field type="float" name="psi_deg" units="deg">Load yaw angle.</field>
      <field type="float" name="p_dps" units="deg/s">Load roll rate, L frame.</field>
      <field type="float" name="q_dps" units="deg/s">Load pitch rate, L frame.</field>
      <field type="float" name="r_dps" units="deg/s">Load yaw rate, L frame.</field>
      <field type="float" name="x_ft">Load c.g. x in E, ft.</field>
      <field type="float" name="y_ft">Load c.g. y in E, ft.</field>
      <field type="float" name="z_ft">Load c.g. z in E (down), ft.</field>
      <field type="float" name="u_fps">Inertial velocity along L x, ft/s.</field>
      <field type="float" name="v_fps">Inertial velocity along L y, ft/s.</field>
      <field type="float" name="w_fps">Inertial velocity along L z, ft/s.</field>
      <field type="float" name="airspeed_kt">Tunnel or flight airspeed, kt.</field>
    </message>
    <message id="43101" name="CONEX_HOOK_FORCES">
      <description>Force the cables exert on each hook: magnitude in g (divided by load weight) and its two gimbal angles; forward-hook lateral position and command.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulation time since the run started.</field>
      <field type="float" name="tau_fwd_g">Forward hook force magnitude, g.</field>
      <field type="float" name="tau_rear_g">Rear hook force magnitude, g.</field>
      <field type="float" name="theta_fwd_deg" units="deg">Forward hook force angle, positive when the load trails aft.</field>
      <field type="float" name="phi_fwd_deg" units="deg">Forward hook force angle, positive when the load hangs right.</field>
      <field type="float" name="theta_rear_deg" units="deg">Rear hook force angle, positive when the load trails aft.</field>
      <field type="float" name="phi_rear_deg" units="deg">Rear hook force angle, positive when the load hangs right.</field>
      <field type="float" name="y_hook_fwd_ft">Forward hook lateral position (measured), ft.</field>
      <field type="float" name="y_cmd_ft">Forward hook lateral command, ft.</field>
    </message>
    <message id="43102" name="CONEX_CABLE_TENSIONS">
      <description>Tension of the four sling cables (1 rear-left, 2 rear-right, 3 front-right, 4 front-left).</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulation time since the run started.</field>
      <field type="float" name="T1_lb">Cable 1 tension, lb.</field>
      <field type="float" name="T2_lb">Cable 2 tension, lb.</field>
      <field type="float" name="T3_lb">Cable 3 tension, lb.</field>
      <field type="float" name="T4_lb">Cable 4 tension, lb.</field>
      <field type="uint8_t" name="slack_mask" enum="CONEX_CABLE_SLACK" display="bitmask">Cables at or below the slack threshold.</field>
    </message>
    <message id="43103" name="CONEX_CONTROLLERS">
      <description>State of the active cargo hook (ACH), cable-length controller (CLC) and yaw-rate damper (YRD).</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Simulation time since the run started.</field>
      <field type="float" name="ach_y_cmd_ft">ACH lateral hook command, ft.</field>
      <field type="float" name="clc_length_rear_ft">Rear cables' unstretched length the cable-length controller commands, ft.</field>
      <field type="float" name="yrd_y_cmd_ft">Yaw-rate damper lateral hook command, ft.</field>
      <field type="uint8_t" name="ach_on">1 when the ACH is engaged.</field>
      <field type="uint8_t" name="clc_on">1 when the cable-length controller is engaged.</field>
      <field type="uint8_t" name="yrd_on">1 when the yaw-rate damper is engaged.</field>
    </message>
  </messages>
</mavlink>
