<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="em_actuator" instantiationToken="{03cc1e58-b85e-de34-f42a-5b8e602c0d8b}" description="Electromagnetic actuator (armature, spring, coil) of Benosman, CDC 2015, eq. nonlin_model, with its state reset at every cycle through the discrete input &apos;cycle&apos;" author="MES auto-tuning project" version="0.1.0" generationTool="fmi3-slave 0.1.0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="em_actuator" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="true" providesEvaluateDiscreteStates="false"/>
  <CoSimulation modelIdentifier="em_actuator" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="true" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
    <Unit name="1">
      <BaseUnit/>
    </Unit>
    <Unit name="A">
      <BaseUnit A="1"/>
    </Unit>
    <Unit name="A/s">
      <BaseUnit s="-1" A="1"/>
    </Unit>
    <Unit name="N">
      <BaseUnit kg="1" m="1" s="-2"/>
    </Unit>
    <Unit name="N.m2/A2">
      <BaseUnit kg="1" m="3" s="-2" A="-2"/>
    </Unit>
    <Unit name="N/m">
      <BaseUnit kg="1" s="-2"/>
    </Unit>
    <Unit name="Ohm">
      <BaseUnit kg="1" m="2" s="-3" A="-2"/>
    </Unit>
    <Unit name="V">
      <BaseUnit kg="1" m="2" s="-3" A="-1"/>
    </Unit>
    <Unit name="kg">
      <BaseUnit kg="1"/>
    </Unit>
    <Unit name="kg/s">
      <BaseUnit kg="1" s="-1"/>
    </Unit>
    <Unit name="m">
      <BaseUnit m="1"/>
    </Unit>
    <Unit name="m/s">
      <BaseUnit m="1" s="-1"/>
    </Unit>
    <Unit name="m/s2">
      <BaseUnit m="1" s="-2"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Cycle resets and other events, with their time"/>
    <Category name="logStatusWarning" description="Calls that returned fmi3Warning"/>
    <Category name="logStatusDiscard" description="Calls that returned fmi3Discard: the physics left its valid domain"/>
    <Category name="logStatusError" description="Calls that returned fmi3Error: illegal calls and bad arguments, with the reason"/>
    <Category name="logStatusFatal" description="Calls that returned fmi3Fatal"/>
    <Category name="logAll" description="Every message"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" tolerance="1e-8" stepSize="1e-5"/>
  <ModelVariables>
    <Float64 name="mass" valueReference="0" description="Armature mass m" causality="parameter" variability="fixed" initial="exact" unit="kg" min="0.0" start="0.27"/>
    <Float64 name="coil_resistance" valueReference="1" description="Coil resistance R" causality="parameter" variability="fixed" initial="exact" unit="Ohm" min="0.0" start="6.0"/>
    <Float64 name="damping" valueReference="2" description="Nominal damping coefficient eta (the true one adds delta_damping)" causality="parameter" variability="fixed" initial="exact" unit="kg/s" start="7.53"/>
    <Float64 name="spring_stiffness" valueReference="3" description="Nominal spring stiffness k, 158 N/mm (the true one adds delta_stiffness)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="158000.0"/>
    <Float64 name="spring_rest_position" valueReference="4" description="Rest position x0 of the spring" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.008"/>
    <Float64 name="coil_a" valueReference="5" description="Coil constant a (inductance L = a/(b+x))" causality="parameter" variability="fixed" initial="exact" unit="N.m2/A2" min="0.0" start="1.496e-5"/>
    <Float64 name="coil_b" valueReference="6" description="Coil constant b (magnetic gap offset)" causality="parameter" variability="fixed" initial="exact" unit="m" min="0.0" start="4e-5"/>
    <Float64 name="delta_stiffness" valueReference="7" description="True minus nominal spring stiffness (the model uncertainty)" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="0.0"/>
    <Float64 name="delta_damping" valueReference="8" description="True minus nominal damping" causality="parameter" variability="fixed" initial="exact" unit="kg/s" start="0.0"/>
    <Float64 name="x_start" valueReference="9" description="Position at start and after every cycle reset (0.01 mm)" causality="parameter" variability="fixed" initial="exact" unit="m" start="1e-5"/>
    <Float64 name="v_start" valueReference="10" description="Velocity at start and after every cycle reset (0.1 mm/s)" causality="parameter" variability="fixed" initial="exact" unit="m/s" start="0.0001"/>
    <Float64 name="max_substep" valueReference="11" description="With integrator = 2 (fixed-step RK4): the largest substep; each communication step is split into equal substeps no longer than this" causality="parameter" variability="fixed" initial="exact" unit="s" min="1e-12" start="5e-6"/>
    <Float64 name="i_start" valueReference="12" description="Current at start and after every reset: balances the true spring force at x_start" causality="calculatedParameter" variability="fixed" initial="calculated" unit="A"/>
    <Float64 name="u" valueReference="13" description="Coil voltage; extrapolated over a step with its input derivatives" causality="input" variability="continuous" unit="V" start="0.0"/>
    <Int32 name="cycle" valueReference="14" description="Cycle counter, the same on both FMUs: a doStep that sees a new value ends the cycle; the plant integrates that step and resets its state to (x_start, v_start, i_start) at the END of the step, so raise it for the step that ends at the cycle boundary" causality="input" variability="discrete" start="0"/>
    <Float64 name="x" valueReference="15" description="Armature position x_a (a continuous state in Model Exchange)" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="v" valueReference="16" description="Armature velocity dx_a/dt (a continuous state in Model Exchange)" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="acc" valueReference="17" description="Armature acceleration of the true plant" causality="output" variability="continuous" initial="calculated" unit="m/s2"/>
    <Float64 name="i" valueReference="18" description="Coil current (a continuous state in Model Exchange)" causality="output" variability="continuous" initial="calculated" unit="A"/>
    <Float64 name="magnetic_force" valueReference="19" description="Electromagnetic force a i^2/(2(b+x)^2)" causality="output" variability="continuous" initial="calculated" unit="N"/>
    <Int32 name="resets" valueReference="20" description="Number of cycle resets applied since initialization" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="max_substeps" valueReference="21" description="Most internal substeps one doStep may take: a communication step that needs more (h / max_substep) is refused with fmi2Error; at most 1e6, so that no parameter makes one call run for more than about a second" causality="parameter" variability="fixed" initial="exact" min="1" max="1000000" start="200000"/>
    <Int32 name="integrator" valueReference="22" description="1: error-controlled Dormand-Prince 8(5) at relative tolerance rtol, substeps of at most 0.5 ms (default); 2: classical RK4 on equal substeps of at most max_substep" causality="parameter" variability="fixed" initial="exact" min="1" max="2" start="1"/>
    <Float64 name="rtol" valueReference="23" description="With integrator = 1: relative tolerance per substep (absolute: rtol times 0.1 mm, 1 mm/s, 1 A); the default keeps one communication step within 1e-9 relative of the exact solution" causality="parameter" variability="fixed" initial="exact" unit="1" min="1e-14" max="0.001" start="1e-8"/>
    <Float64 name="der(x)" valueReference="24" description="Time derivative of x (= v)" causality="local" variability="continuous" initial="calculated" unit="m/s" derivative="15"/>
    <Float64 name="der(v)" valueReference="25" description="Time derivative of v (= acc)" causality="local" variability="continuous" initial="calculated" unit="m/s2" derivative="16"/>
    <Float64 name="der(i)" valueReference="26" description="Time derivative of the coil current, (b+x)/a (u - R i) + i v/(b+x)" causality="local" variability="continuous" initial="calculated" unit="A/s" derivative="18"/>
    <Clock name="cycle_reset" valueReference="27" description="FMI 3.0: activated by the importer in Event Mode at a cycle boundary, it resets the state to (x_start, v_start, i_start) at that event and counts one reset (the clock path of the cycle reset; the Int32 input &apos;cycle&apos; is the other, for importers without clocks: use one of the two)" causality="input" variability="discrete" canBeDeactivated="false" intervalVariability="triggered"/>
    <Float64 name="time" valueReference="28" description="Simulation time" causality="independent" variability="continuous" unit="s"/>
    <Float64 name="event_indicator_0" valueReference="29" description="Model Exchange event indicator 0: its sign change is a state event (fmi3GetEventIndicators)" causality="local" variability="continuous" initial="calculated" unit="1"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="15" dependencies="15 27"/>
    <Output valueReference="16" dependencies="16 27"/>
    <Output valueReference="17" dependencies="15 16 18 27"/>
    <Output valueReference="18" dependencies="18 27"/>
    <Output valueReference="19" dependencies="15 18 27"/>
    <Output valueReference="20" dependencies="27"/>
    <ContinuousStateDerivative valueReference="24" dependencies="16"/>
    <ContinuousStateDerivative valueReference="25" dependencies="15 16 18"/>
    <ContinuousStateDerivative valueReference="26" dependencies="13 15 16 18"/>
    <InitialUnknown valueReference="12" dependencies="3 4 5 6 7 9"/>
    <InitialUnknown valueReference="15" dependencies="9"/>
    <InitialUnknown valueReference="16" dependencies="10"/>
    <InitialUnknown valueReference="17" dependencies="0 2 3 4 5 6 7 8 9 10"/>
    <InitialUnknown valueReference="18" dependencies="3 4 5 6 7 9"/>
    <InitialUnknown valueReference="19" dependencies="3 4 5 6 7 9"/>
    <InitialUnknown valueReference="20" dependencies=""/>
    <InitialUnknown valueReference="24" dependencies="10"/>
    <InitialUnknown valueReference="25" dependencies="0 2 3 4 5 6 7 8 9 10"/>
    <InitialUnknown valueReference="26" dependencies="1 3 4 5 6 7 9 10 13"/>
    <EventIndicator valueReference="29"/>
  </ModelStructure>
</fmiModelDescription>
