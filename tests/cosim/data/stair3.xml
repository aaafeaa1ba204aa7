<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Stair"
  instantiationToken="{7d2e4f10-9a3b-4c8d-b1e6-2f5a8c3d9e71}" generationTool="crm-cosim tests"
  description="y = u, x' = u, count + 1 at every whole time; asks to terminate when count reaches stop"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="stair3"/>
  <CoSimulation modelIdentifier="stair3" canHandleVariableCommunicationStepSize="true"/>
  <ModelVariables>
    <Float64 name="time" valueReference="6" causality="independent" variability="continuous"/>
    <Float64 name="u" valueReference="0" causality="input" variability="continuous" start="0"/>
    <Float64 name="y" valueReference="1" causality="output" variability="continuous"/>
    <Float64 name="x" valueReference="2" causality="output" variability="continuous" initial="exact" start="0"/>
    <Float64 name="der(x)" valueReference="3" causality="local" variability="continuous" derivative="2"/>
    <Float64 name="count" valueReference="4" causality="output" variability="discrete" initial="exact" start="0"/>
    <Float64 name="stop" valueReference="5" causality="parameter" variability="fixed" start="1e9"/>
    <Float64 name="init_hang" valueReference="7" causality="parameter" variability="fixed" start="0" description="seconds exit-initialisation sleeps"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1" dependencies="0" dependenciesKind="dependent"/>
    <Output valueReference="2"/>
    <Output valueReference="4"/>
    <ContinuousStateDerivative valueReference="3"/>
    <InitialUnknown valueReference="1"/>
    <InitialUnknown valueReference="3"/>
  </ModelStructure>
</fmiModelDescription>
