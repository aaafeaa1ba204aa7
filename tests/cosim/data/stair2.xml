<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Stair"
  guid="{0c5b8a39-2f7e-4c61-9d3a-5e8f1b2c7a40}" generationTool="crm-cosim tests"
  description="y = u, x' = u, count + 1 at every whole time; asks to terminate when count reaches stop"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="stair2"/>
  <CoSimulation modelIdentifier="stair2" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="x" valueReference="2" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="der(x)" valueReference="3" causality="local" variability="continuous" initial="calculated"><Real derivative="3"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="count" valueReference="4" causality="output" variability="discrete" initial="exact"><Real start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="stop" valueReference="5" causality="parameter" variability="fixed" initial="exact"><Real start="1e9"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="init_hang" valueReference="7" causality="parameter" variability="fixed" initial="exact" description="seconds exit-initialisation sleeps"><Real start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies="1" dependenciesKind="dependent"/>
      <Unknown index="3" dependencies=""/>
      <Unknown index="5" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="4" dependencies="1" dependenciesKind="dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="2" dependencies="1" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="1" dependenciesKind="dependent"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
