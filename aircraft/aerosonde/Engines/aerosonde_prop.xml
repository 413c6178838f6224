<?xml version="1.0"?>
<!--
  Fixed-pitch two-blade 16 x 12 in pusher propeller of the aerosonde airframe (testbed project).
  Coefficient curves written for this project: static C_T 0.094 falling to zero thrust near
  J = 1.05 (pitch/diameter ~0.78), C_P 0.055 static; peak efficiency J C_T / C_P ~0.80 near
  J = 0.7, which is near its cruise advance ratio at 25-30 m/s. Beyond J ~1.1 the propeller
  windmills (negative thrust and power).
  ixx: blades plus the motor rotor, rounded up so that JSBSim's trim (which time-marches
  the propeller with a 0.5 s step) converges; the throttle-to-thrust lag is still ~0.5 s.
-->
<propeller name="aerosonde_prop">
  <ixx unit="KG*M2"> 0.004 </ixx>
  <diameter unit="IN"> 16 </diameter>
  <numblades> 2 </numblades>
  <gearratio> 1.0 </gearratio>
  <table name="C_THRUST" type="internal">
    <tableData>
        0.00    0.0940
        0.10    0.0923
        0.20    0.0884
        0.30    0.0828
        0.40    0.0758
        0.50    0.0674
        0.60    0.0577
        0.70    0.0468
        0.80    0.0348
        0.90    0.0217
        1.00    0.0075
        1.10   -0.0011
        1.20   -0.0032
        1.40   -0.0074
        1.60   -0.0116
        2.00   -0.0200
    </tableData>
  </table>
  <table name="C_POWER" type="internal">
    <tableData>
        0.00    0.0550
        0.10    0.0549
        0.20    0.0543
        0.30    0.0531
        0.40    0.0512
        0.50    0.0485
        0.60    0.0450
        0.70    0.0405
        0.80    0.0350
        0.90    0.0285
        1.00    0.0209
        1.10    0.0121
        1.20    0.0021
        1.40   -0.0215
        1.60   -0.0504
        2.00   -0.1251
    </tableData>
  </table>
</propeller>
