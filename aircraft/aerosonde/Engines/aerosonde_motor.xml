<?xml version="1.0"?>
<!--
  Electric motor of the aerosonde airframe (testbed project): JSBSim's electric engine
  delivers throttle * rated power to the shaft. 1.2 kW is close to the original Aerosonde's
  ~1.3 kW piston engine.
-->
<electric_engine name="aerosonde_motor">
  <power unit="WATTS"> 1200.0 </power>
</electric_engine>
