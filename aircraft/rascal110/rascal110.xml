<?xml version="1.0"?>
<!--
  rascal110: a small electric fixed-wing UAV of the Rascal 110 class, written for the
  testbed project (not a copy of any published model).

  Published class figures (method.md section 7): span 2.8 m, wing area 0.98 m^2, chord
  0.35 m, about 6 kg, CL_alpha about 5 /rad, CL_max about 1.4, CD0 about 0.03; stall near
  8-9 m/s, level flight 15-40 m/s. Everything else is a textbook estimate for this layout
  (high wing with dihedral, long tail boom, conventional tail): aspect ratio 8, Oswald
  factor 0.8 (induced drag factor k = 1/(pi e AR) = 0.05), static margin 16 % of the chord
  (Cm_alpha / CL_alpha = -0.16), tail volume damping Cm_q = -12.

  Structural frame: x aft from the spinner, y right, z up, metres. The aerodynamic
  reference point coincides with the centre of gravity, so the pitching-moment
  coefficients below are the moments about the CG.

  Sign conventions of the surfaces (radians at fcs/*-pos-rad): positive elevator is
  trailing edge down (nose down), positive aileron rolls right, positive rudder yaws left.

  No <output> element: the testbed reads properties directly.
-->
<fdm_config name="rascal110" version="2.0" release="BETA">

  <fileheader>
    <author>testbed project</author>
    <description>Rascal 110 class electric UAV, 2.8 m span, 6 kg</description>
    <license licenseName="MIT" licenseURL="https://opensource.org/licenses/MIT"/>
  </fileheader>

  <metrics>
    <wingarea unit="M2"> 0.98 </wingarea>
    <wingspan unit="M"> 2.80 </wingspan>
    <chord unit="M"> 0.35 </chord>
    <htailarea unit="M2"> 0.18 </htailarea>
    <htailarm unit="M"> 1.05 </htailarm>
    <vtailarea unit="M2"> 0.09 </vtailarea>
    <vtailarm unit="M"> 1.10 </vtailarm>
    <location name="AERORP" unit="M">
      <x> 0.42 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
    <location name="EYEPOINT" unit="M">
      <x> 0.15 </x> <y> 0.0 </y> <z> 0.05 </z>
    </location>
    <location name="VRP" unit="M">
      <x> 0.42 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </metrics>

  <mass_balance>
    <!-- wing ~1.6 kg spread over 2.8 m, fuselage and boom ~4.4 kg over 1.9 m -->
    <ixx unit="KG*M2"> 1.05 </ixx>
    <iyy unit="KG*M2"> 0.90 </iyy>
    <izz unit="KG*M2"> 1.85 </izz>
    <ixz unit="KG*M2"> 0.04 </ixz>
    <emptywt unit="KG"> 6.0 </emptywt>
    <location name="CG" unit="M">
      <x> 0.42 </x> <y> 0.0 </y> <z> 0.0 </z>
    </location>
  </mass_balance>

  <ground_reactions>
    <!-- tail-dragger: two main wheels ahead of the CG, a tail wheel; static load ~59 N -->
    <contact type="BOGEY" name="LEFT_MAIN">
      <location unit="M"> <x> 0.30 </x> <y> -0.22 </y> <z> -0.28 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 2500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 120 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="RIGHT_MAIN">
      <location unit="M"> <x> 0.30 </x> <y> 0.22 </y> <z> -0.28 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 2500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 120 </damping_coeff>
      <max_steer unit="DEG"> 0 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="BOGEY" name="TAIL">
      <location unit="M"> <x> 1.60 </x> <y> 0.0 </y> <z> -0.08 </z> </location>
      <static_friction> 0.8 </static_friction>
      <dynamic_friction> 0.5 </dynamic_friction>
      <rolling_friction> 0.03 </rolling_friction>
      <spring_coeff unit="N/M"> 1500 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 80 </damping_coeff>
      <max_steer unit="DEG"> 20 </max_steer>
      <brake_group> NONE </brake_group>
      <retractable> 0 </retractable>
    </contact>
    <contact type="STRUCTURE" name="LEFT_WINGTIP">
      <location unit="M"> <x> 0.45 </x> <y> -1.40 </y> <z> 0.10 </z> </location>
      <static_friction> 1.0 </static_friction>
      <dynamic_friction> 1.0 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 300 </damping_coeff>
    </contact>
    <contact type="STRUCTURE" name="RIGHT_WINGTIP">
      <location unit="M"> <x> 0.45 </x> <y> 1.40 </y> <z> 0.10 </z> </location>
      <static_friction> 1.0 </static_friction>
      <dynamic_friction> 1.0 </dynamic_friction>
      <spring_coeff unit="N/M"> 5000 </spring_coeff>
      <damping_coeff unit="N/M/SEC"> 300 </damping_coeff>
    </contact>
  </ground_reactions>

  <propulsion>
    <!-- engine and propeller files are found in this folder's Engines/ sub-folder -->
    <engine file="rascal_motor">
      <feed> 0 </feed>
      <thruster file="rascal_prop">
        <location unit="M"> <x> -0.02 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
        <orient unit="DEG"> <roll> 0.0 </roll> <pitch> 0.0 </pitch> <yaw> 0.0 </yaw> </orient>
        <sense> 1 </sense>
        <p_factor> 0.0 </p_factor>
      </thruster>
    </engine>
    <!-- the battery: a notional tank so the engine has a feed; it holds no consumable mass -->
    <tank type="FUEL" number="0">
      <location unit="M"> <x> 0.42 </x> <y> 0.0 </y> <z> 0.0 </z> </location>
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
    <!-- lift coefficient of the wing-body against alpha: CL0 0.2, CL_alpha 5 /rad in the
         linear range, CL_max 1.4 at 14.3 deg, then a stall break -->
    <function name="aero/coefficient/CL_basic">
      <description>Lift coefficient against angle of attack</description>
      <table>
        <independentVar lookup="row"> aero/alpha-rad </independentVar>
        <tableData>
          -1.57   0.00
          -0.50  -0.70
          -0.30  -1.00
          -0.20  -0.80
           0.00   0.20
           0.22   1.30
           0.25   1.40
           0.28   1.30
           0.35   1.00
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
      <function name="aero/force/L_q">
        <description>Lift due to pitch rate (CL_q = 7)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
          <value> 7.0 </value>
        </product>
      </function>
      <function name="aero/force/L_de">
        <description>Lift due to elevator (CL_de = 0.35: trailing edge down adds tail lift)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> 0.35 </value>
        </product>
      </function>
    </axis>

    <axis name="DRAG">
      <function name="aero/force/D_polar">
        <description>Parabolic polar: CD0 0.03 + k CL^2, k = 0.05; grows past the stall</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <sum>
            <value> 0.03 </value>
            <product>
              <value> 0.05 </value>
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
        <description>Drag due to elevator deflection (0.05 |de|)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <abs> <property> fcs/elevator-pos-rad </property> </abs>
          <value> 0.05 </value>
        </product>
      </function>
    </axis>

    <axis name="SIDE">
      <function name="aero/force/Y_beta">
        <description>Side force due to sideslip (CY_beta = -0.35)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/beta-rad </property>
          <value> -0.35 </value>
        </product>
      </function>
      <function name="aero/force/Y_r">
        <description>Side force due to yaw rate (CY_r = 0.2)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <value> 0.2 </value>
        </product>
      </function>
      <function name="aero/force/Y_dr">
        <description>Side force due to rudder (CY_dr = 0.15)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> 0.15 </value>
        </product>
      </function>
    </axis>

    <axis name="ROLL">
      <function name="aero/moment/l_beta">
        <description>Roll due to sideslip, dihedral effect (Cl_beta = -0.06)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> -0.06 </value>
        </product>
      </function>
      <function name="aero/moment/l_p">
        <description>Roll damping (Cl_p = -0.45)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <value> -0.45 </value>
        </product>
      </function>
      <function name="aero/moment/l_r">
        <description>Roll due to yaw rate (Cl_r = 0.05 + CL/4)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <sum>
            <value> 0.05 </value>
            <product> <value> 0.25 </value> <property> aero/coefficient/CL_basic </property> </product>
          </sum>
        </product>
      </function>
      <function name="aero/moment/l_da">
        <description>Roll due to aileron (Cl_da = 0.18)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> 0.18 </value>
        </product>
      </function>
      <function name="aero/moment/l_dr">
        <description>Roll due to rudder (Cl_dr = 0.006)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> 0.006 </value>
        </product>
      </function>
    </axis>

    <axis name="PITCH">
      <function name="aero/moment/m_0">
        <description>Pitching moment at zero alpha (Cm0 = 0.02)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <value> 0.02 </value>
        </product>
      </function>
      <function name="aero/moment/m_alpha">
        <description>Static stability (Cm_alpha = -0.8 in the linear range, stronger past the stall)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <table>
            <independentVar lookup="row"> aero/alpha-rad </independentVar>
            <tableData>
              -1.57   1.40
              -0.30   0.24
               0.00   0.00
               0.30  -0.24
               1.57  -1.40
            </tableData>
          </table>
        </product>
      </function>
      <function name="aero/moment/m_q">
        <description>Pitch damping (Cm_q = -12)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property>
          <property> velocities/q-aero-rad_sec </property>
          <value> -12.0 </value>
        </product>
      </function>
      <function name="aero/moment/m_alphadot">
        <description>Pitch damping due to alpha rate (Cm_alphadot = -4)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> aero/ci2vel </property>
          <property> aero/alphadot-rad_sec </property>
          <value> -4.0 </value>
        </product>
      </function>
      <function name="aero/moment/m_de">
        <description>Pitch due to elevator (Cm_de = -1.2)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/cbarw-ft </property>
          <property> fcs/elevator-pos-rad </property>
          <value> -1.2 </value>
        </product>
      </function>
    </axis>

    <axis name="YAW">
      <function name="aero/moment/n_beta">
        <description>Weathercock stability (Cn_beta = 0.09: vertical tail volume 0.036 x lift slope 3 /rad, less the fuselage)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/beta-rad </property>
          <value> 0.09 </value>
        </product>
      </function>
      <function name="aero/moment/n_p">
        <description>Yaw due to roll rate (Cn_p = -0.04)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/p-aero-rad_sec </property>
          <value> -0.04 </value>
        </product>
      </function>
      <function name="aero/moment/n_r">
        <description>Yaw damping (Cn_r = -0.10)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> aero/bi2vel </property>
          <property> velocities/r-aero-rad_sec </property>
          <value> -0.10 </value>
        </product>
      </function>
      <function name="aero/moment/n_da">
        <description>Adverse yaw due to aileron (Cn_da = -0.01)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/left-aileron-pos-rad </property>
          <value> -0.01 </value>
        </product>
      </function>
      <function name="aero/moment/n_dr">
        <description>Yaw due to rudder (Cn_dr = -0.055)</description>
        <product>
          <property> aero/qbar-psf </property>
          <property> metrics/Sw-sqft </property>
          <property> metrics/bw-ft </property>
          <property> fcs/rudder-pos-rad </property>
          <value> -0.055 </value>
        </product>
      </function>
    </axis>
  </aerodynamics>

</fdm_config>
