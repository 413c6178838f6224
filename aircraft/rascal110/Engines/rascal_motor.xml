<?xml version="1.0"?>
<!--
  Brushless electric motor of the rascal110 airframe (testbed project).
  JSBSim's electric engine delivers throttle * rated power to the shaft; the
  propeller's power curve sets the RPM. 2.2 kW is at the top of the 1-2 kW class
  named in method.md and leaves a margin to accelerate at 35-40 m/s.
-->
<electric_engine name="rascal_motor">
  <power unit="WATTS"> 2200.0 </power>
</electric_engine>
