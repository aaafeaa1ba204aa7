<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Types"
  guid="{9e8d7c6b-5a4f-4e3d-8c2b-1a0f9e8d7c6b}" generationTool="crm-cosim tests"
  description="every FMI 2 type as an input echoed by an output, and x' = real_in"
  variableNamingConvention="flat" numberOfEventIndicators="0">
  <ModelExchange modelIdentifier="types2" canGetAndSetFMUstate="true"/>
  <CoSimulation modelIdentifier="types2" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="true"/>
  <TypeDefinitions>
    <SimpleType name="Colour">
      <Enumeration>
        <Item name="red" value="1"/>
        <Item name="green" value="2"/>
        <Item name="blue" value="3"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>
  <ModelVariables>
    <!-- 1 --><ScalarVariable name="real_in" valueReference="1" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="real_discrete_in" valueReference="2" causality="input" variability="discrete"><Real start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="integer_in" valueReference="3" causality="input" variability="discrete"><Integer start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="boolean_in" valueReference="4" causality="input" variability="discrete"><Boolean start="false"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="enum_in" valueReference="5" causality="input" variability="discrete"><Enumeration declaredType="Colour" start="1"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="string_in" valueReference="6" causality="input" variability="discrete"><String start=""/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="real_out" valueReference="101" causality="output" variability="continuous"><Real/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="real_discrete_out" valueReference="102" causality="output" variability="discrete"><Real/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="integer_out" valueReference="103" causality="output" variability="discrete"><Integer/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="boolean_out" valueReference="104" causality="output" variability="discrete"><Boolean/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="enum_out" valueReference="105" causality="output" variability="discrete"><Enumeration declaredType="Colour"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="string_out" valueReference="106" causality="output" variability="discrete" description="the label"><String/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="x" valueReference="120" causality="output" variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="der(x)" valueReference="121" causality="local" variability="continuous" initial="calculated"><Real derivative="13"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="label" valueReference="130" causality="parameter" variability="fixed" initial="exact"><String start="none"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies="1"/>
      <Unknown index="8" dependencies="2"/>
      <Unknown index="9" dependencies="3"/>
      <Unknown index="10" dependencies="4"/>
      <Unknown index="11" dependencies="5"/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
    </Outputs>
    <Derivatives>
      <Unknown index="14" dependencies="1"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="7" dependencies="1"/>
      <Unknown index="8" dependencies="2"/>
      <Unknown index="9" dependencies="3"/>
      <Unknown index="10" dependencies="4"/>
      <Unknown index="11" dependencies="5"/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="14" dependencies="1"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
