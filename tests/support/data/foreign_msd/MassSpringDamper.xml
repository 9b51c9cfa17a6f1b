<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="MassSpringDamper" guid="{GUID}"
    description="m x'' + c x' + k x = F" generationTool="tests/test_foreign_system.py"
    variableNamingConvention="structured">
  <CoSimulation modelIdentifier="MassSpringDamper" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="4" stepSize="0.02"/>
  <ModelVariables>
    <ScalarVariable name="m" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real unit="kg" start="1.0" min="0"/></ScalarVariable>
    <ScalarVariable name="c" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real unit="N.s/m" start="0.5"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real unit="N/m" start="4.0"/></ScalarVariable>
    <ScalarVariable name="x0" valueReference="3" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="v0" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Real unit="m/s" start="0.0"/></ScalarVariable>
    <ScalarVariable name="F" valueReference="5" causality="input" variability="continuous"><Real unit="N" start="0.0"/></ScalarVariable>
    <ScalarVariable name="x" valueReference="6" causality="output" variability="continuous" initial="calculated"><Real unit="m"/></ScalarVariable>
    <ScalarVariable name="v" valueReference="7" causality="output" variability="continuous" initial="calculated"><Real unit="m/s"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="7" dependencies=""/>
      <Unknown index="8" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="7" dependencies="4"/>
      <Unknown index="8" dependencies="5"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
