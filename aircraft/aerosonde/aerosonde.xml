<?xml version="1.0"?>
<!--
  aerosonde: an Aerosonde-class small UAV (pusher propeller, 2.9 m span, 11 kg), written for
  the testbed project from the coefficients that Beard & McLain publish for the Aerosonde
  ("Small Unmanned Aircraft: Theory and Practice"): S = 0.55 m^2, b = 2.8956 m,
  c = 0.18994 m, Jx 0.8244, Jy 1.135, Jz 1.759, Jxz 0.1204 kg m^2; CL0 0.28,
  CL_alpha 3.45, CD0 0.03, Cm0 -0.02338, Cm_alpha -0.38, Cm_q -3.6, Cm_de -0.5; lateral:
  CY_beta -0.98, Cl_beta -0.12, Cl_p -0.26, Cl_r 0.14, Cl_da 0.08, Cn_beta 0.25,
  Cn_p 0.022, Cn_r -0.35, Cn_da 0.06.
  Where the first edition's signs contradict its own conventions (CL_de -0.36 with
  Cm_de < 0; the rudder's CY_dr -0.17 with Cn_dr < 0), the second edition's values are used:
  CL_de 0.13, CY_dr 0.19, Cl_dr 0.0024, Cn_dr -0.069. The mass is the second edition's 11 kg.
  The induced drag uses e = 0.9 and AR = b^2/S = 15.2 (k = 0.0233); the lift curve bends
  to CL_max 1.2 at 16 deg (stall near 16.3 m/s at 11 kg).

  The book's propulsion model is replaced by JSBSim's electric engine (1.2 kW) driving a
  16 in pusher propeller behind the fuselage, on the x-axis through the CG.

  Structural frame: x aft from the nose, y right, z up, metres; aerodynamic reference point
  at the CG. Positive elevator is trailing edge down, positive aileron rolls right, positive
  rudder yaws left. No <output> element.
-->
<fdm_config name="aerosonde" version="2.0" release="BETA">

  <fileheader>
    <author>testbed project</author>
    <description>Aerosonde-class UAV, 2.9 m span, 11 kg, coefficients of Beard and McLain</description>
    <license licenseName="MIT" licenseURL="https://opensource.org/licenses/MIT"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.55 </wingarea>
    <wingspan unit="M"> 2.8956 </wingspan>
    <chord unit="M"> 0.18994 </chord>
    <htailarea unit="M2"> 0.10 </htailarea>
    <htailarm unit="M"> 0.80 </htailarm>
    <vtailarea unit="M2"> 0.06 </vtailarea>
    <vtailarm unit="M"> 0.80 </vtailarm>
    <location name="AERORP" unit="M">
      <x> 0.60 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.10 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.60 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </metrics>

  <mass_balance>
    <ixx unit="KG*M2"> 0.8244 </ixx>
    <iyy unit="KG*M2"> 1.135 </iyy>
    <izz unit="KG*M2"> 1.759 </izz>
    <ixz unit="KG*M2"> 0.1204 </ixz>
    <emptywt unit="KG"> 11.0 </emptywt>
    <location name="CG" unit="M">
      <x> 0.60 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </mass_balance>

  <ground_reactions>
    <!-- no undercarriage: catapult launch and belly landing on skids -->
    <contact type="STRUCTURE" name="NOSE_SKID">
      <location unit="M"> <x> 0.15 </x> <y> 0.0 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 4000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 250 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="BELLY_SKID">
      <location unit="M"> <x> 0.75 </x> <y> 0.0 </y> <z> -0.12 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 4000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 250 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WINGTIP">
      <location unit="M"> <x> 0.62 </x> <y> -1.45 </y> <z> 0.05 </z> </location>
      <static_friction> 1.0 </static_friction>
      <dynamic_friction> 1.0 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 300 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WINGTIP">
      <location unit="M"> <x> 0.62 </x> <y> 1.45 </y> <z> 0.05 </z> </location>
      <static_friction> 1.0 </static_friction>
      <dynamic_friction> 1.0 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 300 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="TAIL">
      <location unit="M"> <x> 1.45 </x> <y> 0.0 </y> <z> -0.05 </z> </location>
      <static_friction> 0.6 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <spring_coeff unit="N/M"> 3000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 200 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- engine and propeller files are found in this folder's Engines/ sub-folder -->
    <engine file="aerosonde_motor">
      <feed> 0 </feed>
      <thruster file="aerosonde_prop">
        <location unit="M"> <x> 1.20 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0.0 </roll> <pitch> 0.0 </pitch> <yaw> 0.0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
    <!-- the battery: a notional tank so the engine has a feed; it holds no consumable mass -->
    <tank type="FUEL" number="0">
      <location unit="M"> <x> 0.60 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
      <capacity unit="LBS"> 0.001 </capacity>
      <contents unit="LBS"> 0.001 </contents>
    </tank>
  </propulsion>

  <!-- the autopilot (set-points ap/*) runs before the surface mapping below -->
  <system file="autopilot"/>

  <flight_control name="surfaces">
    <!-- ap/enable selects the autopilot's outputs; with it off (during trim) the normalised
         commands and trims of fcs/ drive the surfaces as for a stock JSBSim model -->
    <channel name="pitch">
      <summer name="fcs/pitch-manual-norm">
        <input> fcs/elevator-cmd-norm </input>
        <input> fcs/pitch-trim-cmd-norm </input>
      </summer>
      <switch name="fcs/pitch-selected-norm">
        <default value="fcs/pitch-manual-norm"/>
        <test value="ap/elevator-cmd-norm"> ap/enable GT 0.5 </test>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </switch>
      <aerosurface_scale name="fcs/elevator-control">
        <input> fcs/pitch-selected-norm </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>
        <output> fcs/elevator-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="roll">
      <summer name="fcs/roll-manual-norm">
        <input> fcs/aileron-cmd-norm </input>
        <input> fcs/roll-trim-cmd-norm </input>
      </summer>
      <switch name="fcs/roll-selected-norm">
        <default value="fcs/roll-manual-norm"/>
        <test value="ap/aileron-cmd-norm"> ap/enable GT 0.5 </test>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </switch>
      <aerosurface_scale name="fcs/aileron-control">
        <input> fcs/roll-selected-norm </input>
        <range> <min> -0.3491 </min> <max> 0.3491 </max> </range>
        <output> fcs/left-aileron-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="yaw">
      <summer name="fcs/yaw-manual-norm">
        <input> fcs/rudder-cmd-norm </input>
        <input> fcs/yaw-trim-cmd-norm </input>
      </summer>
      <switch name="fcs/yaw-selected-norm">
        <default value="fcs/yaw-manual-norm"/>
        <test value="ap/rudder-cmd-norm"> ap/enable GT 0.5 </test>
        <clipto> <min> -1 </min> <max> 1 </max> </clipto>
      </switch>
      <aerosurface_scale name="fcs/rudder-control">
        <input> fcs/yaw-selected-norm </input>
        <range> <min> -0.4363 </min> <max> 0.4363 </max> </range>
        <output> fcs/rudder-pos-rad </output>
      </aerosurface_scale>
    </channel>
    <channel name="throttle">
      <switch name="fcs/throttle-selected-norm">
        <default value="fcs/throttle-cmd-norm"/>
        <test value="ap/throttle-cmd-norm"> ap/enable GT 0.5 </test>
        <clipto> <min> 0 </min> <max> 1 </max> </clipto>
        <output> fcs/throttle-pos-norm </output>
      </switch>
    </channel>
  </flight_control>

  <aerodynamics>
    <!-- lift coefficient against alpha: CL0 0.28, CL_alpha 3.45 /rad up to 12 deg, bending to
         CL_max 1.2 at 16 deg, then a stall break -->
    <function name="aero/coefficient/CL_basic">
      <description>Lift coefficient against angle of attack</description>
      <table>
        <independentVar lookup="row"> aero/alpha-rad </independentVar>
        <tableData>
          -1.57   0.00
          -0.50  -0.60
          -0.30  -0.75
          -0.20  -0.41
           0.00   0.28
           0.21   1.0045
           0.245  1.12
           0.28   1.20
           0.32   1.00
           0.60   0.90
           1.57   0.00
        </tableData>
      </table>
    </function>

    <axis name="LIFT">
      <function name="aero/force/L_alpha">
        <description>Lift due to alpha</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/coefficient/CL_basic </property>
        </product>
      </function>
      <function name="aero/force/L_de">
        <description>Lift due to elevator (CL_de = 0.13)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> 0.13 </value>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/D_polar">
        <description>Parabolic polar: CD0 0.03 + k CL^2, k = 1/(pi 0.9 15.2) = 0.0233; grows past the stall</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <value> 0.03 </value>
            <product>
              <value> 0.0233 </value>
              <property> aero/coefficient/CL_basic </property>
              <property> aero/coefficient/CL_basic </property>
            </product>
            <table>
              <independentVar lookup="row"> aero/alpha-rad </independentVar>
              <tableData>
                -1.57  1.20
                -0.30  0.10
                -0.22  0.00
                 0.22  0.00
                 0.30  0.10
                 1.57  1.20
              </tableData>
            </table>
          </sum>
        </product>
      </function>
      <function name="aero/force/D_beta">
        <description>Drag due to sideslip (0.15 beta^2)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/beta-rad </property>
          <property> aero/beta-rad </property>
          <value> 0.15 </value>
        </product>
      </function>
      <function name="aero/force/D_de">
        <description>Drag due to elevator deflection (0.0135 |de|)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <abs> <property> fcs/elevator-pos-rad </property> </abs>
          <value> 0.0135 </value>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/Y_beta">
        <description>Side force due to sideslip (CY_beta = -0.98)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/beta-rad </property>
          <value> -0.98 </value>
        </product>
      </function>
      <function name="aero/force/Y_dr">
        <description>Side force due to rudder (CY_dr = 0.19)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> 0.19 </value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/l_beta">
        <description>Roll due to sideslip, dihedral effect (Cl_beta = -0.12)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> -0.12 </value>
        </product>
      </function>
      <function name="aero/moment/l_p">
        <description>Roll damping (Cl_p = -0.26)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <value> -0.26 </value>
        </product>
      </function>
      <function name="aero/moment/l_r">
        <description>Roll due to yaw rate (Cl_r = 0.14)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <value> 0.14 </value>
        </product>
      </function>
      <function name="aero/moment/l_da">
        <description>Roll due to aileron (Cl_da = 0.08)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> 0.08 </value>
        </product>
      </function>
      <function name="aero/moment/l_dr">
        <description>Roll due to rudder (Cl_dr = 0.0024)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> 0.0024 </value>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/m_0">
        <description>Pitching moment at zero alpha (Cm0 = -0.02338)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> -0.02338 </value>
        </product>
      </function>
      <function name="aero/moment/m_alpha">
        <description>Static stability (Cm_alpha = -0.38 in the linear range, stronger past the stall)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <table>
            <independentVar lookup="row"> aero/alpha-rad </independentVar>
            <tableData>
              -1.57   1.00
              -0.30   0.114
               0.00   0.00
               0.30  -0.114
               1.57  -1.00
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/moment/m_q">
        <description>Pitch damping (Cm_q = -3.6)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
          <value> -3.6 </value>
        </product>
      </function>
      <function name="aero/moment/m_de">
        <description>Pitch due to elevator (Cm_de = -0.5)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> -0.5 </value>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/n_beta">
        <description>Weathercock stability (Cn_beta = 0.25)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> 0.25 </value>
        </product>
      </function>
      <function name="aero/moment/n_p">
        <description>Yaw due to roll rate (Cn_p = 0.022)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <value> 0.022 </value>
        </product>
      </function>
      <function name="aero/moment/n_r">
        <description>Yaw damping (Cn_r = -0.35)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <value> -0.35 </value>
        </product>
      </function>
      <function name="aero/moment/n_da">
        <description>Yaw due to aileron (Cn_da = 0.06)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> 0.06 </value>
        </product>
      </function>
      <function name="aero/moment/n_dr">
        <description>Yaw due to rudder (Cn_dr = -0.069)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> -0.069 </value>
        </product>
      </function>
    </axis>
  </aerodynamics>

</fdm_config>
