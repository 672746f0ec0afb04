<?xml version="1.0" encoding="UTF-8"?>
<!-- QuadrotorC: hand-written C implementation of the Quadrotor plant interface (see docs/vendor_plant.md).
     Variable names, causalities, types, units and parameter defaults are those of the Python plant
     (components/plant/quadrotor_fmu.py); value references are this FMU's own: the master maps by name. -->
<fmiModelDescription fmiVersion="2.0" modelName="QuadrotorC" guid="{da661fcc-c5cf-585f-ac7e-9ecd17af01b7}" description="Quadrotor plant (paper eq 1-15) in C, same interface and arithmetic as the Python Quadrotor" author="quadrotor-cosim project" license="MIT" version="0.1.0" generationTool="hand-written C" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="QuadrotorC" needsExecutionTool="false" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true" canGetAndSetFMUstate="true" canSerializeFMUstate="true" providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="quadrotor.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad/s2">
      <BaseUnit s="-2" rad="1"/>
      <DisplayUnit name="deg/s2" factor="57.29577951308232"/>
    </Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
      <DisplayUnit name="rpm" factor="9.549296585513721"/>
    </Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.s2/rad2"><BaseUnit kg="1" m="1" rad="-2"/></Unit>
    <Unit name="N.m.s2/rad2"><BaseUnit kg="1" m="2" rad="-2"/></Unit>
    <Unit name="kg/s"><BaseUnit kg="1" s="-1"/></Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Warnings (e.g. rotor-speed clamp first active)"/>
    <Category name="logStatusError" description="Errors: bad calls, bad parameter values"/>
    <Category name="logCalls" description="Every FMI call"/>
    <Category name="logAll" description="Everything"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="10.0" stepSize="0.01"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="x" valueReference="0" description="inertial x position [paper: eta_x]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="vx" valueReference="1" description="inertial x velocity [paper: eta_x_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="y" valueReference="2" description="inertial y position [paper: eta_y]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="vy" valueReference="3" description="inertial y velocity [paper: eta_y_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="z" valueReference="4" description="inertial z position (up) [paper: eta_z]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="vz" valueReference="5" description="inertial z velocity [paper: eta_z_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="phi" valueReference="6" description="roll angle [paper: xi_phi]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="phi_dot" valueReference="7" description="roll angle rate [paper: xi_phi_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="theta" valueReference="8" description="pitch angle [paper: xi_theta]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="theta_dot" valueReference="9" description="pitch angle rate [paper: xi_theta_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="psi" valueReference="10" description="yaw angle [paper: xi_psi]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="psi_dot" valueReference="11" description="yaw angle rate [paper: xi_psi_dot]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="rotor_speed_1" valueReference="12" description="speed of rotor 1 over the last step, from eq 15 (clamped) [paper: Omega_1]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="rotor_speed_2" valueReference="13" description="speed of rotor 2 over the last step, from eq 15 (clamped) [paper: Omega_2]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="rotor_speed_3" valueReference="14" description="speed of rotor 3 over the last step, from eq 15 (clamped) [paper: Omega_3]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="rotor_speed_4" valueReference="15" description="speed of rotor 4 over the last step, from eq 15 (clamped) [paper: Omega_4]" causality="output" variability="continuous" initial="calculated">
      <Real unit="rad/s"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="thrust" valueReference="100" description="total rotor thrust U1 (eq 7, 13) [paper: U_1]" causality="input" variability="continuous">
      <Real start="0.0" unit="N"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="tau_roll" valueReference="101" description="body roll torque = l*U2 (eq 13, 45) [paper: l U_2]" causality="input" variability="continuous">
      <Real start="0.0" unit="N.m"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="tau_pitch" valueReference="102" description="body pitch torque = l*U3 (eq 13, 46) [paper: l U_3]" causality="input" variability="continuous">
      <Real start="0.0" unit="N.m"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="tau_yaw" valueReference="103" description="body yaw torque = U4 (eq 13, 47) [paper: U_4]" causality="input" variability="continuous">
      <Real start="0.0" unit="N.m"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="d_x" valueReference="104" description="disturbance acceleration on x (eq 13) [paper: d_x]" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s2"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="d_y" valueReference="105" description="disturbance acceleration on y (eq 13) [paper: d_y]" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s2"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="d_z" valueReference="106" description="disturbance acceleration on z (eq 13) [paper: d_z]" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s2"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="d_phi" valueReference="107" description="disturbance acceleration on phi (eq 13) [paper: d_phi]" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s2"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="d_theta" valueReference="108" description="disturbance acceleration on theta (eq 13) [paper: d_theta]" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s2"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="d_psi" valueReference="109" description="disturbance acceleration on psi (eq 13) [paper: d_psi]" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s2"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="w_x" valueReference="110" description="process-noise increment added to x once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="w_vx" valueReference="111" description="process-noise increment added to vx once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="w_y" valueReference="112" description="process-noise increment added to y once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="w_vy" valueReference="113" description="process-noise increment added to vy once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="w_z" valueReference="114" description="process-noise increment added to z once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="w_vz" valueReference="115" description="process-noise increment added to vz once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="w_phi" valueReference="116" description="process-noise increment added to phi once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="w_phi_dot" valueReference="117" description="process-noise increment added to phi_dot once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="w_theta" valueReference="118" description="process-noise increment added to theta once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="w_theta_dot" valueReference="119" description="process-noise increment added to theta_dot once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="w_psi" valueReference="120" description="process-noise increment added to psi once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="w_psi_dot" valueReference="121" description="process-noise increment added to psi_dot once per communication step" causality="input" variability="continuous">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="m" valueReference="200" description="vehicle mass (Table 1) [paper: m]" causality="parameter" variability="fixed">
      <Real start="0.486" unit="kg" min="1e-06"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="g" valueReference="201" description="gravitational acceleration (Table 1) [paper: g]" causality="parameter" variability="fixed">
      <Real start="9.81" unit="m/s2" min="0.0"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="Ixx" valueReference="202" description="inertia about body x (Table 1) [paper: I_xx]" causality="parameter" variability="fixed">
      <Real start="0.004856" unit="kg.m2" min="1e-12"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="Iyy" valueReference="203" description="inertia about body y (Table 1) [paper: I_yy]" causality="parameter" variability="fixed">
      <Real start="0.004856" unit="kg.m2" min="1e-12"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="Izz" valueReference="204" description="inertia about body z (Table 1) [paper: I_zz]" causality="parameter" variability="fixed">
      <Real start="0.008801" unit="kg.m2" min="1e-12"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="Ir" valueReference="205" description="rotor inertia, gyroscopic term eq 11/13 (Table 1) [paper: I_r]" causality="parameter" variability="fixed">
      <Real start="2.83e-05" unit="kg.m2" min="0.0"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="l" valueReference="206" description="arm length, centre of mass to rotor (Table 1 'd (m)') [paper: l]" causality="parameter" variability="fixed">
      <Real start="0.25" unit="m" min="1e-09"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="k_d" valueReference="207" description="rotor thrust factor eq 7/15 (Table 1 'd (N.m.s2)') [paper: k_d]" causality="parameter" variability="fixed">
      <Real start="2.98e-05" unit="N.s2/rad2" min="1e-15"/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="k_p" valueReference="208" description="rotor drag factor eq 12/15 (Table 1 'k_p (N.s2)') [paper: k_p]" causality="parameter" variability="fixed">
      <Real start="3.23e-07" unit="N.m.s2/rad2" min="1e-15"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="c_dx" valueReference="209" description="translational drag x, eq 8 (Table 1) [paper: c_dx]" causality="parameter" variability="fixed">
      <Real start="0.000556" unit="kg/s" min="0.0"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="c_dy" valueReference="210" description="translational drag y, eq 8 (Table 1) [paper: c_dy]" causality="parameter" variability="fixed">
      <Real start="0.000556" unit="kg/s" min="0.0"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="c_dz" valueReference="211" description="translational drag z, eq 8 (Table 1) [paper: c_dz]" causality="parameter" variability="fixed">
      <Real start="0.000635" unit="kg/s" min="0.0"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="k_dx" valueReference="212" description="rotational friction x, eq 10 (not in Table 1) [paper: k_dx]" causality="parameter" variability="fixed">
      <Real start="0.0" unit="N.m.s2/rad2" min="0.0"/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="k_dy" valueReference="213" description="rotational friction y, eq 10 (not in Table 1) [paper: k_dy]" causality="parameter" variability="fixed">
      <Real start="0.0" unit="N.m.s2/rad2" min="0.0"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="k_dz" valueReference="214" description="rotational friction z, eq 10 (not in Table 1) [paper: k_dz]" causality="parameter" variability="fixed">
      <Real start="0.0" unit="N.m.s2/rad2" min="0.0"/>
    </ScalarVariable>
    <!-- index 54 -->
    <ScalarVariable name="omega_max" valueReference="215" description="maximum rotor speed, 0 for none (eq 15 clamp)" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad/s" min="0.0"/>
    </ScalarVariable>
    <!-- index 55 -->
    <ScalarVariable name="x_0" valueReference="300" description="initial x" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 56 -->
    <ScalarVariable name="vx_0" valueReference="301" description="initial vx" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 57 -->
    <ScalarVariable name="y_0" valueReference="302" description="initial y" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 58 -->
    <ScalarVariable name="vy_0" valueReference="303" description="initial vy" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 59 -->
    <ScalarVariable name="z_0" valueReference="304" description="initial z" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m"/>
    </ScalarVariable>
    <!-- index 60 -->
    <ScalarVariable name="vz_0" valueReference="305" description="initial vz" causality="parameter" variability="fixed">
      <Real start="0.0" unit="m/s"/>
    </ScalarVariable>
    <!-- index 61 -->
    <ScalarVariable name="phi_0" valueReference="306" description="initial phi" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 62 -->
    <ScalarVariable name="phi_dot_0" valueReference="307" description="initial phi_dot" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 63 -->
    <ScalarVariable name="theta_0" valueReference="308" description="initial theta" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 64 -->
    <ScalarVariable name="theta_dot_0" valueReference="309" description="initial theta_dot" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 65 -->
    <ScalarVariable name="psi_0" valueReference="310" description="initial psi" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad"/>
    </ScalarVariable>
    <!-- index 66 -->
    <ScalarVariable name="psi_dot_0" valueReference="311" description="initial psi_dot" causality="parameter" variability="fixed">
      <Real start="0.0" unit="rad/s"/>
    </ScalarVariable>
    <!-- index 67 -->
    <ScalarVariable name="substeps" valueReference="400" description="RK4 steps per communication step" causality="parameter" variability="fixed">
      <Integer start="1" min="1" max="100000"/>
    </ScalarVariable>
    <!-- index 68 -->
    <ScalarVariable name="model" valueReference="500" description="dynamics: 'paper' (eq 13) or 'rigid_body' (eq 1-6) (one of: paper, rigid_body)" causality="parameter" variability="fixed">
      <String start="paper"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="2" dependencies=""/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="4" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="2" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="3" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="4" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="5" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="6" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="7" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="8" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="9" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="10" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="11" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="12" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="13" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="14" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="15" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="16" dependencies="39 40 41 42 43 44 45 46 47 48 49 50 51 52 53 54 55 56 57 58 59 60 61 62 63 64 65 66 67 68" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
