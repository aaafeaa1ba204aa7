<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Misbehaving"
  guid="{fb163256-1286-4b81-bebc-5e22c5cb7e94}" generationTool="crm-cosim tests"
  description="x' = -x + u, y = x, z = x^2; crashes, hangs or fails at t = fail_at on demand (fault: 0 none, 1 abort, 2 segfault, 3 exit(3), 4 hang, 5 error, 6 y NaN)"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="misbehaving" completedIntegratorStepNotNeeded="false"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <CoSimulation modelIdentifier="misbehaving" canHandleVariableCommunicationStepSize="true"
    canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>
  <LogCategories>
    <Category name="logStatusError" description="Calls that return fmi2Error"/>
  </LogCategories>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="x" valueReference="0" causality="local" variability="continuous" initial="calculated" description="the state"><Real/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="der(x)" valueReference="1" causality="local" variability="continuous" initial="calculated"><Real derivative="1"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="u" valueReference="2" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="y" valueReference="3" causality="output" variability="continuous" initial="calculated" description="x (NaN from fail_at on with fault 6)"><Real/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="z" valueReference="4" causality="output" variability="continuous" initial="calculated" description="x^2"><Real/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="x0" valueReference="5" causality="parameter" variability="fixed" initial="exact" description="x at the start"><Real start="1"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="fail_at" valueReference="6" causality="parameter" variability="tunable" initial="exact" description="time of the fault"><Real start="0.5"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="hang_seconds" valueReference="7" causality="parameter" variability="tunable" initial="exact" description="wall time the hang fault sleeps"><Real start="3600"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="fault" valueReference="8" causality="parameter" variability="tunable" initial="exact" description="0 none, 1 abort, 2 segfault, 3 exit(3), 4 hang, 5 error, 6 y NaN"><Integer start="0" min="0" max="6"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="4" dependencies="1" dependenciesKind="dependent"/>
      <Unknown index="5" dependencies="1" dependenciesKind="dependent"/>
    </Outputs>
    <Derivatives>
      <Unknown index="2" dependencies="1 3" dependenciesKind="dependent dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1" dependencies="6" dependenciesKind="dependent"/>
      <Unknown index="2" dependencies="3 6" dependenciesKind="dependent dependent"/>
      <Unknown index="4" dependencies="6" dependenciesKind="dependent"/>
      <Unknown index="5" dependencies="6" dependenciesKind="dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
