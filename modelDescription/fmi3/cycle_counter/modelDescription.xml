<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="cycle_counter" instantiationToken="{9d86c5bb-a607-0a89-4a59-a79d9ce9763c}" description="Cycle counter of the MES auto-tuning loop: outputs the plant&apos;s and the controller&apos;s cycle input, changing in time for the step that ends at each cycle boundary" author="MES auto-tuning project" version="0.1.0" generationTool="fmi3-slave 0.1.0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="cycle_counter" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="true" providesEvaluateDiscreteStates="false"/>
  <CoSimulation modelIdentifier="cycle_counter" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="0" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="true" providesEvaluateDiscreteStates="false"/>
  <UnitDefinitions>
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
  <DefaultExperiment startTime="0.0" stopTime="1.0" tolerance="1e-10" stepSize="1e-5"/>
  <ModelVariables>
    <Float64 name="cycle_time" valueReference="0" description="Cycle length T: the same value as the controller&apos;s cycle_time (the paper&apos;s t_f), 1 ms to 1e4 s" causality="parameter" variability="fixed" initial="exact" unit="s" min="0.001" max="10000.0" start="1.0"/>
    <Int32 name="lead_steps" valueReference="1" description="How many communication steps ahead of the boundary the counter changes: 1 for a Jacobi master (libcosim, Ecos, fmpy&apos;s simulate_ssp: the default), 0 for a Gauss-Seidel master that steps this FMU first and passes its output on before the others step" causality="parameter" variability="fixed" initial="exact" min="0" max="1" start="1"/>
    <Int32 name="cycle" valueReference="2" description="The cycle counter for the plant&apos;s and the controller&apos;s cycle inputs: floor((t + (lead_steps + 1/2) h) / cycle_time) at communication point t, h the last communication step; in Model Exchange floor(t / cycle_time), changing at time events at the cycle boundaries" causality="output" variability="discrete" initial="calculated"/>
    <Clock name="cycle_tick" valueReference="3" description="FMI 3.0 Co-Simulation: ticks at the end of the fmi3DoStep that ends at a cycle boundary k*cycle_time (the step whose end is within half a step of it), which then returns eventHandlingNeeded = true; active in the Event Mode that follows until fmi3UpdateDiscreteStates. For the plant&apos;s and the controller&apos;s input clocks cycle_reset; the Int32 output &apos;cycle&apos; still counts, for importers without clocks (lead_steps does not move the tick)" causality="output" variability="discrete" canBeDeactivated="false" intervalVariability="triggered"/>
    <Float64 name="time" valueReference="4" description="Simulation time" causality="independent" variability="continuous" unit="s"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="3" dependencies="4"/>
    <InitialUnknown valueReference="2" dependencies="0"/>
    <InitialUnknown valueReference="3" dependencies=""/>
  </ModelStructure>
</fmiModelDescription>
