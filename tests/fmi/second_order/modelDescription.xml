<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="second_order_stage"
  guid="{5e0c7d2a-2f1b-4d8e-9a43-second-order}" variableNamingConvention="flat" numberOfEventIndicators="0"
  description="x'' + 2 zeta w x' + w^2 x = w^2 g u (tests/fmi/second_order/second_order.c)">
  <CoSimulation modelIdentifier="second_order" canHandleVariableCommunicationStepSize="true">
    <SourceFiles>
      <File name="second_order.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="V"/><Unit name="m"/><Unit name="m/s"/><Unit name="m/V"/><Unit name="Hz"/>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="1e-4"/>
  <ModelVariables>
    <ScalarVariable name="u_V" valueReference="0" causality="input" variability="continuous">
      <Real start="0" unit="V"/></ScalarVariable>
    <ScalarVariable name="x_m" valueReference="1" causality="output" variability="continuous" initial="exact">
      <Real start="0" unit="m"/></ScalarVariable>
    <ScalarVariable name="v_m_per_s" valueReference="2" causality="output" variability="continuous" initial="exact">
      <Real start="0" unit="m/s"/></ScalarVariable>
    <ScalarVariable name="gain_m_per_V" valueReference="3" causality="parameter" variability="fixed">
      <Real start="1e-6" unit="m/V"/></ScalarVariable>
    <ScalarVariable name="natural_frequency_Hz" valueReference="4" causality="parameter" variability="fixed">
      <Real start="300" unit="Hz"/></ScalarVariable>
    <ScalarVariable name="damping_ratio" valueReference="5" causality="parameter" variability="fixed">
      <Real start="0.2"/></ScalarVariable>
    <ScalarVariable name="substeps_per_step" valueReference="6" causality="parameter" variability="fixed">
      <Integer start="20"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="2"/><Unknown index="3"/></Outputs>
  </ModelStructure>
</fmiModelDescription>
