<?xml version="1.0" encoding="UTF-8"?>
<!-- The model description of tests/vendor_min_pantograph.c: an ordinary vendor pantograph, FMI 2.0
     co-simulation, one input (the wire height), no FMU state, vendor units (mm, N, km/h). -->
<fmiModelDescription
  fmiVersion="2.0"
  modelName="VendorMinPantograph"
  guid="{3d9b6f2a-71c4-4b8e-a0d5-9e2c6f14b7a3}"
  description="two-mass pantograph with penalty contact, mm units (FMI 2.0, hand-written C)"
  author="vendor"
  version="1.0"
  generationTool="hand-written C (ocl-cosim tests)"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <CoSimulation
    modelIdentifier="vendor_min_pantograph"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="false"
    canGetAndSetFMUstate="false"
    canSerializeFMUstate="false"
    providesDirectionalDerivative="false"/>

  <UnitDefinitions>
    <Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N/mm"><BaseUnit kg="1" s="-2" factor="1000"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="km/h"><BaseUnit m="1" s="-1" factor="0.2777777777777778"/></Unit>
    <Unit name="N/(km/h)"><BaseUnit kg="1" s="-1" factor="3.6"/></Unit>
    <Unit name="N/(km/h)^2"><BaseUnit kg="1" m="-1" factor="12.96"/></Unit>
  </UnitDefinitions>

  <LogCategories>
    <Category name="logEvents" description="life-cycle messages (debug logging on)"/>
    <Category name="logStatusWarning" description="warnings"/>
    <Category name="logStatusError" description="errors"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.001"/>

  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="z_wire" valueReference="0" causality="input" variability="continuous"
                    description="contact wire height (held over each step)">
      <Real unit="mm" start="5300"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="F_contact" valueReference="1" causality="output"
                    variability="continuous" initial="calculated"
                    description="contact force pushing the wire up (0 until the first step)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="z_head" valueReference="2" causality="output" variability="continuous"
                    initial="calculated"
                    description="pantograph head height (the wire height until the first step)">
      <Real unit="mm"/>
    </ScalarVariable>
    <!-- index 4.. -->
    <ScalarVariable name="F_static" valueReference="10" causality="parameter" variability="fixed"
                    description="static uplift force, on the frame mass">
      <Real unit="N" start="120"/>
    </ScalarVariable>
    <ScalarVariable name="v_train" valueReference="11" causality="parameter" variability="fixed"
                    description="train speed, for the aerodynamic force">
      <Real unit="km/h" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="c_aero2" valueReference="12" causality="parameter" variability="fixed"
                    description="F_aero = c_aero2 v^2 + c_aero1 v + c_aero0 on the head, v in km/h">
      <Real unit="N/(km/h)^2" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="c_aero1" valueReference="13" causality="parameter" variability="fixed"
                    description="linear aerodynamic coefficient">
      <Real unit="N/(km/h)" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="c_aero0" valueReference="14" causality="parameter" variability="fixed"
                    description="constant aerodynamic force">
      <Real unit="N" start="0"/>
    </ScalarVariable>
    <ScalarVariable name="k_contact" valueReference="15" causality="parameter"
                    variability="fixed" description="penalty contact stiffness">
      <Real unit="N/mm" start="50" min="0"/>
    </ScalarVariable>
    <ScalarVariable name="m_head" valueReference="16" causality="parameter" variability="fixed"
                    description="head mass">
      <Real unit="kg" start="7.2"/>
    </ScalarVariable>
    <ScalarVariable name="m_frame" valueReference="17" causality="parameter" variability="fixed"
                    description="frame mass">
      <Real unit="kg" start="15.0"/>
    </ScalarVariable>
    <ScalarVariable name="k_head" valueReference="18" causality="parameter" variability="fixed"
                    description="head spring, head to frame">
      <Real unit="N/m" start="4200"/>
    </ScalarVariable>
    <ScalarVariable name="k_frame" valueReference="19" causality="parameter" variability="fixed"
                    description="frame spring, frame to roof">
      <Real unit="N/m" start="50"/>
    </ScalarVariable>
    <ScalarVariable name="d_head" valueReference="20" causality="parameter" variability="fixed"
                    description="head damper, head to frame">
      <Real unit="N.s/m" start="10"/>
    </ScalarVariable>
    <ScalarVariable name="d_frame" valueReference="21" causality="parameter" variability="fixed"
                    description="frame damper, frame to roof">
      <Real unit="N.s/m" start="90"/>
    </ScalarVariable>
    <ScalarVariable name="z_working" valueReference="22" causality="parameter"
                    variability="fixed"
                    description="working height: against a wire here the static force is F_static + F_aero">
      <Real unit="mm" start="5300"/>
    </ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2"/>
      <Unknown index="3"/>
    </InitialUnknowns>
  </ModelStructure>

</fmiModelDescription>
