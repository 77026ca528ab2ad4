<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Quadcopter"
  guid="{bf46c209-a8bc-407c-99c9-39172a76e9f4}"
  description="Quadcopter rigid-body dynamics (eq. 1-7 of the formation-pursuit paper): thrust and three torque commands in, the 12-element state (ENU world frame, FLU body, ZYX Euler) out. Fixed-step RK4 with substeps of at most 1 ms; ground at z = 0."
  generationTool="encircle (hand-written C)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="Quadcopter"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="false">
    <SourceFiles>
      <File name="model.c"/>
      <File name="fmi2.c"/>
    </SourceFiles>
  </CoSimulation>

  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad">
      <BaseUnit rad="1"/>
      <DisplayUnit name="deg" factor="57.29577951308232"/>
    </Unit>
    <Unit name="rad/s">
      <BaseUnit rad="1" s="-1"/>
      <DisplayUnit name="deg/s" factor="57.29577951308232"/>
    </Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m.s"><BaseUnit kg="1" m="2" s="-1"/></Unit>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logStatusError" description="Errors: bad inputs, blown-up states, misuse of the API"/>
    <Category name="logAll" description="All messages"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.01"/>

  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="calculated"
      description="Position East (x), world frame ENU">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated"
      description="Position North (y), world frame ENU">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="z" valueReference="2" causality="output" variability="continuous" initial="calculated"
      description="Height above ground (z, Up), world frame ENU; the ground is z = 0">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="vx" valueReference="3" causality="output" variability="continuous" initial="calculated"
      description="Velocity East, world frame ENU">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="vy" valueReference="4" causality="output" variability="continuous" initial="calculated"
      description="Velocity North, world frame ENU">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="vz" valueReference="5" causality="output" variability="continuous" initial="calculated"
      description="Velocity Up, world frame ENU">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="phi" valueReference="6" causality="output" variability="continuous" initial="calculated"
      description="Roll angle (ZYX Euler, body FLU)">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="theta" valueReference="7" causality="output" variability="continuous" initial="calculated"
      description="Pitch angle (ZYX Euler, body FLU); positive pitch accelerates East at zero yaw">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="psi" valueReference="8" causality="output" variability="continuous" initial="calculated"
      description="Yaw angle (ZYX Euler), measured from East, counter-clockwise">
      <Real unit="rad" displayUnit="deg"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="p" valueReference="9" causality="output" variability="continuous" initial="calculated"
      description="Body roll rate (about body x, FLU); the model takes phi' = p">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="q" valueReference="10" causality="output" variability="continuous" initial="calculated"
      description="Body pitch rate (about body y, FLU); the model takes theta' = q">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="r" valueReference="11" causality="output" variability="continuous" initial="calculated"
      description="Body yaw rate (about body z, FLU); the model takes psi' = r">
      <Real unit="rad/s" displayUnit="deg/s"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="U1" valueReference="12" causality="input" variability="continuous"
      description="Total thrust along body z (Up)">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="U2" valueReference="13" causality="input" variability="continuous"
      description="Roll command: roll torque is U2*l [N.m]; p' gains U2*l/Jxx">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="U3" valueReference="14" causality="input" variability="continuous"
      description="Pitch command: pitch torque is U3*l [N.m]; q' gains U3*l/Jyy">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="U4" valueReference="15" causality="input" variability="continuous"
      description="Yaw command: yaw torque is U4*d [N.m] (eq. 6); r' gains U4*d/Jzz">
      <Real unit="N.m.s" start="0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="m" valueReference="16" causality="parameter" variability="tunable"
      description="Mass (Table I: 1 kg searcher, 1.2 kg target)">
      <Real unit="kg" start="1.0" min="0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="g" valueReference="17" causality="parameter" variability="tunable"
      description="Gravitational acceleration (acts along -z)">
      <Real unit="m/s2" start="9.81"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="Jxx" valueReference="18" causality="parameter" variability="tunable"
      description="Moment of inertia about body x">
      <Real unit="kg.m2" start="0.03" min="0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="Jyy" valueReference="19" causality="parameter" variability="tunable"
      description="Moment of inertia about body y">
      <Real unit="kg.m2" start="0.03" min="0"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="Jzz" valueReference="20" causality="parameter" variability="tunable"
      description="Moment of inertia about body z">
      <Real unit="kg.m2" start="0.04" min="0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="l" valueReference="21" causality="parameter" variability="tunable"
      description="Arm length: multiplies U2 and U3 to give torques">
      <Real unit="m" start="0.2" min="0"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="d" valueReference="22" causality="parameter" variability="tunable"
      description="Drag coefficient (eq. 7): vz' gains -d*vz; also multiplies U4 (eq. 6). Unit 1/s: it multiplies a velocity to give an acceleration">
      <Real unit="1/s" start="3.13e-5" min="0"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="x0" valueReference="23" causality="parameter" variability="fixed"
      description="Initial value of x: position East (x), world frame ENU">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="y0" valueReference="24" causality="parameter" variability="fixed"
      description="Initial value of y: position North (y), world frame ENU">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="z0" valueReference="25" causality="parameter" variability="fixed"
      description="Initial value of z: height above ground (z, Up), world frame ENU; the ground is z = 0">
      <Real unit="m" start="0"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="vx0" valueReference="26" causality="parameter" variability="fixed"
      description="Initial value of vx: velocity East, world frame ENU">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="vy0" valueReference="27" causality="parameter" variability="fixed"
      description="Initial value of vy: velocity North, world frame ENU">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="vz0" valueReference="28" causality="parameter" variability="fixed"
      description="Initial value of vz: velocity Up, world frame ENU">
      <Real unit="m/s" start="0"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="phi0" valueReference="29" causality="parameter" variability="fixed"
      description="Initial value of phi: roll angle (ZYX Euler, body FLU)">
      <Real unit="rad" displayUnit="deg" start="0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="theta0" valueReference="30" causality="parameter" variability="fixed"
      description="Initial value of theta: pitch angle (ZYX Euler, body FLU); positive pitch accelerates East at zero yaw">
      <Real unit="rad" displayUnit="deg" start="0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="psi0" valueReference="31" causality="parameter" variability="fixed"
      description="Initial value of psi: yaw angle (ZYX Euler), measured from East, counter-clockwise">
      <Real unit="rad" displayUnit="deg" start="0"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="p0" valueReference="32" causality="parameter" variability="fixed"
      description="Initial value of p: body roll rate (about body x, FLU); the model takes phi' = p">
      <Real unit="rad/s" displayUnit="deg/s" start="0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="q0" valueReference="33" causality="parameter" variability="fixed"
      description="Initial value of q: body pitch rate (about body y, FLU); the model takes theta' = q">
      <Real unit="rad/s" displayUnit="deg/s" start="0"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="r0" valueReference="34" causality="parameter" variability="fixed"
      description="Initial value of r: body yaw rate (about body z, FLU); the model takes psi' = r">
      <Real unit="rad/s" displayUnit="deg/s" start="0"/>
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
    </Outputs>
    <InitialUnknowns>
      <Unknown index="1" dependencies="24"/>
      <Unknown index="2" dependencies="25"/>
      <Unknown index="3" dependencies="26"/>
      <Unknown index="4" dependencies="27"/>
      <Unknown index="5" dependencies="28"/>
      <Unknown index="6" dependencies="29"/>
      <Unknown index="7" dependencies="30"/>
      <Unknown index="8" dependencies="31"/>
      <Unknown index="9" dependencies="32"/>
      <Unknown index="10" dependencies="33"/>
      <Unknown index="11" dependencies="34"/>
      <Unknown index="12" dependencies="35"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
