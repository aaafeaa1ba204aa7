<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Types"
  instantiationToken="{4b1d7c2e-8f3a-4e6b-9c5d-1a2b3c4d5e6f}" generationTool="crm-cosim tests"
  description="every numeric FMI 3 type as an input echoed by an output, an array, Strings, and x' = f64_in"
  variableNamingConvention="flat">
  <ModelExchange modelIdentifier="types3" canGetAndSetFMUState="true"/>
  <CoSimulation modelIdentifier="types3" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true"/>
  <TypeDefinitions>
    <EnumerationType name="Colour">
      <Item name="red" value="1"/>
      <Item name="green" value="2"/>
      <Item name="blue" value="3"/>
    </EnumerationType>
  </TypeDefinitions>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="f64_in" valueReference="1" causality="input" variability="continuous" start="0"/>
    <Float64 name="f64_discrete_in" valueReference="2" causality="input" variability="discrete" start="0"/>
    <Float32 name="f32_in" valueReference="3" causality="input" variability="continuous" start="0"/>
    <Int8 name="int8_in" valueReference="4" causality="input" variability="discrete" start="0"/>
    <UInt8 name="uint8_in" valueReference="5" causality="input" variability="discrete" start="0"/>
    <Int16 name="int16_in" valueReference="6" causality="input" variability="discrete" start="0"/>
    <UInt16 name="uint16_in" valueReference="7" causality="input" variability="discrete" start="0"/>
    <Int32 name="int32_in" valueReference="8" causality="input" variability="discrete" start="0"/>
    <UInt32 name="uint32_in" valueReference="9" causality="input" variability="discrete" start="0"/>
    <Int64 name="int64_in" valueReference="10" causality="input" variability="discrete" start="0"/>
    <UInt64 name="uint64_in" valueReference="11" causality="input" variability="discrete" start="0"/>
    <Boolean name="bool_in" valueReference="12" causality="input" variability="discrete" start="false"/>
    <Enumeration name="enum_in" valueReference="13" declaredType="Colour" causality="input" variability="discrete" start="1"/>
    <UInt64 name="n" valueReference="131" causality="structuralParameter" variability="fixed" start="3" description="the size of array_in and array_out"/>
    <Float64 name="array_in" valueReference="14" causality="input" variability="continuous" start="1 2 3">
      <Dimension valueReference="131"/>
    </Float64>
    <String name="string_in" valueReference="15" causality="input" variability="discrete">
      <Start value=""/>
    </String>
    <Binary name="binary_in" valueReference="16" causality="input" variability="discrete">
      <Start value=""/>
    </Binary>
    <Float64 name="f64_out" valueReference="101" causality="output" variability="continuous"/>
    <Float64 name="f64_discrete_out" valueReference="102" causality="output" variability="discrete"/>
    <Float32 name="f32_out" valueReference="103" causality="output" variability="continuous"/>
    <Int8 name="int8_out" valueReference="104" causality="output" variability="discrete"/>
    <UInt8 name="uint8_out" valueReference="105" causality="output" variability="discrete"/>
    <Int16 name="int16_out" valueReference="106" causality="output" variability="discrete"/>
    <UInt16 name="uint16_out" valueReference="107" causality="output" variability="discrete"/>
    <Int32 name="int32_out" valueReference="108" causality="output" variability="discrete"/>
    <UInt32 name="uint32_out" valueReference="109" causality="output" variability="discrete"/>
    <Int64 name="int64_out" valueReference="110" causality="output" variability="discrete"/>
    <UInt64 name="uint64_out" valueReference="111" causality="output" variability="discrete"/>
    <Boolean name="bool_out" valueReference="112" causality="output" variability="discrete"/>
    <Enumeration name="enum_out" valueReference="113" declaredType="Colour" causality="output" variability="discrete"/>
    <Float64 name="array_out" valueReference="114" causality="output" variability="continuous" description="twice array_in">
      <Dimension valueReference="131"/>
    </Float64>
    <String name="string_out" valueReference="115" causality="output" variability="discrete" description="the label"/>
    <Binary name="binary_out" valueReference="116" causality="output" variability="discrete" description="binary_in"/>
    <Float64 name="x" valueReference="120" causality="output" variability="continuous" initial="exact" start="0"/>
    <Float64 name="der(x)" valueReference="121" causality="local" variability="continuous" derivative="120"/>
    <String name="label" valueReference="130" causality="parameter" variability="fixed">
      <Start value="none"/>
    </String>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="101" dependencies="1"/>
    <Output valueReference="102" dependencies="2"/>
    <Output valueReference="103" dependencies="3"/>
    <Output valueReference="104" dependencies="4"/>
    <Output valueReference="105" dependencies="5"/>
    <Output valueReference="106" dependencies="6"/>
    <Output valueReference="107" dependencies="7"/>
    <Output valueReference="108" dependencies="8"/>
    <Output valueReference="109" dependencies="9"/>
    <Output valueReference="110" dependencies="10"/>
    <Output valueReference="111" dependencies="11"/>
    <Output valueReference="112" dependencies="12"/>
    <Output valueReference="113" dependencies="13"/>
    <Output valueReference="114" dependencies="14"/>
    <Output valueReference="115"/>
    <Output valueReference="116" dependencies="16"/>
    <Output valueReference="120"/>
    <ContinuousStateDerivative valueReference="121"/>
    <InitialUnknown valueReference="121"/>
  </ModelStructure>
</fmiModelDescription>
