<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="PIController" guid="{GUID}"
    description="u = Kp (r - y) + Ki integral of (r - y)" generationTool="tests/test_foreign_system.py"
    variableNamingConvention="structured">
  <CoSimulation modelIdentifier="PIController" canHandleVariableCommunicationStepSize="true"/>
  <UnitDefinitions>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N/(m.s)"><BaseUnit kg="1" s="-3"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
  </UnitDefinitions>
  <ModelVariables>
    <ScalarVariable name="Kp" valueReference="0" causality="parameter" variability="fixed" initial="exact"><Real unit="N/m" start="10.0"/></ScalarVariable>
    <ScalarVariable name="Ki" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real unit="N/(m.s)" start="8.0"/></ScalarVariable>
    <ScalarVariable name="r" valueReference="2" causality="parameter" variability="fixed" initial="exact"><Real unit="m" start="0.5"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="3" causality="input" variability="continuous"><Real unit="m" start="0.0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="4" causality="output" variability="continuous" initial="calculated"><Real unit="N"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="5" dependencies="4"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="5" dependencies="1 3 4"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
