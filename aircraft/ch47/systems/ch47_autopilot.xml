<?xml version="1.0"?>
<system name="ch47_autopilot">
  <property value="0">ap/ch47/engage</property>
</system>
