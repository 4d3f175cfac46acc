<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Fmi3Tiny" instantiationToken="{f3e1a7c2-0000-4000-8000-000000000003}"
    generationTool="cosim tests (tests/fmihost/tiny3.c)" description="x' = k u, one variable of each FMI 3.0 type">
  <CoSimulation modelIdentifier="Fmi3Tiny" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true"
      canSerializeFMUState="true" canReturnEarlyAfterIntermediateUpdate="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="1" causality="output" variability="continuous" initial="exact" start="0"/>
    <Float64 name="u" valueReference="2" causality="input" variability="continuous" start="1"/>
    <Float64 name="k" valueReference="3" causality="parameter" variability="tunable" start="1"/>
    <Int32 name="mode" valueReference="4" causality="parameter" variability="tunable" start="0"/>
    <Float32 name="f32" valueReference="10" causality="parameter" variability="tunable" start="0"/>
    <Int8 name="i8" valueReference="11" causality="parameter" variability="tunable" start="0"/>
    <UInt8 name="u8" valueReference="12" causality="parameter" variability="tunable" start="0"/>
    <Int16 name="i16" valueReference="13" causality="parameter" variability="tunable" start="0"/>
    <UInt16 name="u16" valueReference="14" causality="parameter" variability="tunable" start="0"/>
    <Int32 name="i32" valueReference="15" causality="parameter" variability="tunable" start="0"/>
    <UInt32 name="u32" valueReference="16" causality="parameter" variability="tunable" start="0"/>
    <Int64 name="i64" valueReference="17" causality="parameter" variability="tunable" start="0"/>
    <UInt64 name="u64" valueReference="18" causality="parameter" variability="tunable" start="0"/>
    <Boolean name="b" valueReference="19" causality="parameter" variability="tunable" start="false"/>
    <Float64 name="arr" valueReference="20" causality="parameter" variability="tunable" start="1 2 3">
      <Dimension start="3"/>
    </Float64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
  </ModelStructure>
</fmiModelDescription>
