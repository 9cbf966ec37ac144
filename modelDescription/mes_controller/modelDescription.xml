<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="mes_controller" guid="{1976983a-0cab-b2bd-e00e-d019ea8f4280}" description="Robust input-output linearizing controller of the electromagnetic actuator with gains auto-tuned cycle after cycle by multi-parametric extremum seeking (Benosman, CDC 2015)" author="MES auto-tuning project" version="0.1.0" generationTool="fmi2-slave 0.1.0" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="mes_controller" canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" maxOutputDerivativeOrder="2" canGetAndSetFMUstate="true" canSerializeFMUstate="true" canNotUseMemoryManagementFunctions="true" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="1">
      <BaseUnit/>
    </Unit>
    <Unit name="1/V2">
      <BaseUnit kg="-2" m="-4" s="6" A="2"/>
    </Unit>
    <Unit name="1/s">
      <BaseUnit s="-1"/>
    </Unit>
    <Unit name="1/s2">
      <BaseUnit s="-2"/>
    </Unit>
    <Unit name="1/s3">
      <BaseUnit s="-3"/>
    </Unit>
    <Unit name="A">
      <BaseUnit A="1"/>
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
    <Unit name="rad/s">
      <BaseUnit s="-1" rad="1"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logEvents" description="Cycle resets and other events, with their time"/>
    <Category name="logStatusWarning" description="Calls that returned fmi2Warning"/>
    <Category name="logStatusDiscard" description="Calls that returned fmi2Discard: the physics left its valid domain"/>
    <Category name="logStatusError" description="Calls that returned fmi2Error: illegal calls and bad arguments, with the reason"/>
    <Category name="logStatusFatal" description="Calls that returned fmi2Fatal"/>
    <Category name="logAll" description="Every message"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" tolerance="1e-10" stepSize="1e-5"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="mass" valueReference="0" description="Nominal armature mass m" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg" min="0.0" start="0.27"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="coil_resistance" valueReference="1" description="Nominal coil resistance R" causality="parameter" variability="fixed" initial="exact">
      <Real unit="Ohm" min="0.0" start="6.0"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="damping" valueReference="2" description="Nominal damping eta" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg/s" start="7.53"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="spring_stiffness" valueReference="3" description="Nominal spring stiffness k" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" start="158000.0"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="spring_rest_position" valueReference="4" description="Spring rest position x0" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.008"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="coil_a" valueReference="5" description="Coil constant a" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N.m2/A2" min="0.0" start="1.496e-5"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="coil_b" valueReference="6" description="Coil constant b" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" min="0.0" start="4e-5"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="delta_stiffness_max" valueReference="7" description="Bound on |true - nominal stiffness|, in d2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="N/m" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="delta_damping_max" valueReference="8" description="Bound on |true - nominal damping|, in d2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="kg/s" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="cycle_time" valueReference="9" description="Duration t_f of the reference motion (one cycle)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="s" min="0.0" start="1.0"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="stroke" valueReference="10" description="Final position x_f of the reference" causality="parameter" variability="fixed" initial="exact">
      <Real unit="m" start="0.0005"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="K1_nominal" valueReference="11" description="Nominal gain K1 (on z1)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s3" start="-500.0"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="K2_nominal" valueReference="12" description="Nominal gain K2 (on z2)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="-125.0"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="K3_nominal" valueReference="13" description="Nominal gain K3 (on z3)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="-26.0"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="k_nominal" valueReference="14" description="Nominal robust (Lyapunov reconstruction) gain k &gt; 0" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1.0"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="C1" valueReference="15" description="Cost weight on z1 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="500.0"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="C2" valueReference="16" description="Cost weight on z2 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="500.0"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="C3" valueReference="17" description="Cost weight on z3 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="10.0"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="cost_scale" valueReference="18" description="Factor applied to z before weighting: 1000 means z in mm, mm/s, mm/s2, the units the paper&apos;s weights imply" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="1000.0"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="cost_kind" valueReference="19" description="1: terminal cost C1 z1^2 + C2 z2^2 + C3 z3^2 at the cycle end (eq. cost_function_example); 2: integral over the cycle of the same plus C_u u^2 (eq. cost_function2)" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="2" start="1"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="C_u" valueReference="20" description="Weight of u^2 in the integral cost (cost_kind = 2)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/V2" min="0.0" start="0.0"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="learning" valueReference="21" description="Auto-tune the gains by extremum seeking; false: passive controller" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="a_K1" valueReference="22" description="Dither amplitude of K1" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s3" start="200.0"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="a_K2" valueReference="23" description="Dither amplitude of K2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s2" start="120.0"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="a_K3" valueReference="24" description="Dither amplitude of K3" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1/s" start="20.0"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="a_k" valueReference="25" description="Dither amplitude of k" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.2"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="w_K1" valueReference="26" description="Dither frequency of K1" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="7.5"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="w_K2" valueReference="27" description="Dither frequency of K2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="5.3"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="w_K3" valueReference="28" description="Dither frequency of K3" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="5.1"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="w_k" valueReference="29" description="Dither frequency of k" causality="parameter" variability="fixed" initial="exact">
      <Real unit="rad/s" start="6.1"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="amplitude_schedule" valueReference="30" description="Paper&apos;s amplitude schedule: amplitudes x Q(1)/2 once Q &lt;= Q(1)/2, x Q(1)/3 once Q &lt;= Q(1)/3" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="safeguard" valueReference="31" description="Never apply gains with a non-Hurwitz s^3 - K3 s^2 - K2 s - K1 or k &lt;= 0; keep the last applied gains instead" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="mes_integration" valueReference="32" description="1: during a cycle integrate the MES with Q held at the last finished cycle&apos;s value (causal, default); 2: at a cycle end integrate over the finished cycle with its own Q" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="2" start="1"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="u_derivative" valueReference="33" description="Output derivatives of u for the plant&apos;s input extrapolation: 1 quadratic through the voltage predicted along the nominal closed loop over the next step (orders 1 and 2, default); 2 tangent along the nominal closed loop (order 1); 3 backward difference of u over the last step (order 1)" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="3" start="1"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="x" valueReference="34" description="Measured armature position" causality="input" variability="continuous">
      <Real unit="m" start="1e-5"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="v" valueReference="35" description="Measured armature velocity" causality="input" variability="continuous">
      <Real unit="m/s" start="0.0001"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="acc" valueReference="36" description="Measured armature acceleration" causality="input" variability="continuous">
      <Real unit="m/s2" start="-0.002788888888888889"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="i" valueReference="37" description="Measured coil current" causality="input" variability="continuous">
      <Real unit="A" start="0.649562790022503"/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="cycle" valueReference="38" description="Cycle counter: a doStep that sees a new value ends the cycle (cost, learning, new gains) and restarts the reference" causality="input" variability="discrete">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="u" valueReference="39" description="Coil voltage of eq. example_u" causality="output" variability="continuous" initial="calculated">
      <Real unit="V"/>
    </ScalarVariable>
    <!-- index 41 -->
    <ScalarVariable name="K1" valueReference="40" description="Gain K1 in use this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s3"/>
    </ScalarVariable>
    <!-- index 42 -->
    <ScalarVariable name="K2" valueReference="41" description="Gain K2 in use this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s2"/>
    </ScalarVariable>
    <!-- index 43 -->
    <ScalarVariable name="K3" valueReference="42" description="Gain K3 in use this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s"/>
    </ScalarVariable>
    <!-- index 44 -->
    <ScalarVariable name="k" valueReference="43" description="Robust gain k in use this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 45 -->
    <ScalarVariable name="Q" valueReference="44" description="Cost of the last finished cycle, in the units set by cost_scale (0 before the first)" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 46 -->
    <ScalarVariable name="iteration" valueReference="45" description="Number of finished cycles" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 47 -->
    <ScalarVariable name="z1" valueReference="46" description="Position tracking error x - x_ref" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 48 -->
    <ScalarVariable name="z2" valueReference="47" description="Velocity tracking error v - v_ref" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 49 -->
    <ScalarVariable name="z3" valueReference="48" description="Acceleration tracking error acc - a_ref" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- index 50 -->
    <ScalarVariable name="x_ref" valueReference="49" description="Reference position" causality="output" variability="continuous" initial="calculated">
      <Real unit="m"/>
    </ScalarVariable>
    <!-- index 51 -->
    <ScalarVariable name="v_ref" valueReference="50" description="Reference velocity" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s"/>
    </ScalarVariable>
    <!-- index 52 -->
    <ScalarVariable name="a_ref" valueReference="51" description="Reference acceleration" causality="output" variability="continuous" initial="calculated">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- index 53 -->
    <ScalarVariable name="Q_first" valueReference="52" description="Q(1), the cost of the first finished cycle (0 before)" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 54 -->
    <ScalarVariable name="gains_rejected" valueReference="53" description="The safeguard refused this cycle&apos;s candidate gains" causality="output" variability="discrete" initial="calculated">
      <Boolean/>
    </ScalarVariable>
    <!-- index 55 -->
    <ScalarVariable name="rejections" valueReference="54" description="Number of cycles whose candidate gains the safeguard refused" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 56 -->
    <ScalarVariable name="K1_candidate" valueReference="55" description="K1 proposed by the extremum seeking for this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s3"/>
    </ScalarVariable>
    <!-- index 57 -->
    <ScalarVariable name="K2_candidate" valueReference="56" description="K2 proposed by the extremum seeking for this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s2"/>
    </ScalarVariable>
    <!-- index 58 -->
    <ScalarVariable name="K3_candidate" valueReference="57" description="K3 proposed by the extremum seeking for this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s"/>
    </ScalarVariable>
    <!-- index 59 -->
    <ScalarVariable name="k_candidate" valueReference="58" description="k proposed by the extremum seeking for this cycle" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 60 -->
    <ScalarVariable name="amplitude_level" valueReference="59" description="Amplitude schedule: 0 initial, 1 x Q(1)/2, 2 x Q(1)/3" causality="output" variability="discrete" initial="calculated">
      <Integer/>
    </ScalarVariable>
    <!-- index 61 -->
    <ScalarVariable name="learner" valueReference="60" description="Learning law: 1 the paper&apos;s MES with its amplitude schedule (default); 2 per-cycle extremum seeking in normalised coordinates theta = ln(K/K_nominal) on ln(Q/Q(1)); 3 window least squares with orthogonal +-1 dithers and a trust-region step" causality="parameter" variability="fixed" initial="exact">
      <Integer min="1" max="3" start="1"/>
    </ScalarVariable>
    <!-- index 62 -->
    <ScalarVariable name="theta_max_K1" valueReference="61" description="Learners 2, 3: upper bound of ln(K1/K1_nominal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="6.0"/>
    </ScalarVariable>
    <!-- index 63 -->
    <ScalarVariable name="theta_max_K2" valueReference="62" description="Learners 2, 3: upper bound of ln(K2/K2_nominal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="7.0"/>
    </ScalarVariable>
    <!-- index 64 -->
    <ScalarVariable name="theta_max_K3" valueReference="63" description="Learners 2, 3: upper bound of ln(K3/K3_nominal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="5.0"/>
    </ScalarVariable>
    <!-- index 65 -->
    <ScalarVariable name="theta_max_k" valueReference="64" description="Learners 2, 3: upper bound of ln(k/k_nominal) (k up to 55; alone, k = 55 changes Q by 0.8 % in the paper&apos;s scenario, and sampled_margin limits it anyway)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="4.0"/>
    </ScalarVariable>
    <!-- index 66 -->
    <ScalarVariable name="theta_min" valueReference="65" description="Learners 2, 3: lower bound of every ln(gain/nominal)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" max="0.0" start="-2.0"/>
    </ScalarVariable>
    <!-- index 67 -->
    <ScalarVariable name="es_w_K1" valueReference="66" description="Learner 2 (rad per cycle): dither frequency of ln K1, per cycle" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.35"/>
    </ScalarVariable>
    <!-- index 68 -->
    <ScalarVariable name="es_w_K2" valueReference="67" description="Learner 2 (rad per cycle): dither frequency of ln K2, per cycle" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1.15"/>
    </ScalarVariable>
    <!-- index 69 -->
    <ScalarVariable name="es_w_K3" valueReference="68" description="Learner 2 (rad per cycle): dither frequency of ln K3, per cycle" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="1.95"/>
    </ScalarVariable>
    <!-- index 70 -->
    <ScalarVariable name="es_w_k" valueReference="69" description="Learner 2 (rad per cycle): dither frequency of ln k, per cycle" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="2.75"/>
    </ScalarVariable>
    <!-- index 71 -->
    <ScalarVariable name="es_amplitude" valueReference="70" description="Learner 2: dither amplitude a0 in ln(gain)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="0.8"/>
    </ScalarVariable>
    <!-- index 72 -->
    <ScalarVariable name="es_amplitude_floor" valueReference="71" description="Learner 2: the amplitude is a0 max(floor, min(1, sqrt(J))), J the low-passed Q/Q(1)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="0.3"/>
    </ScalarVariable>
    <!-- index 73 -->
    <ScalarVariable name="es_gain" valueReference="72" description="Learner 2: centre step per unit of demodulated high-passed ln(Q/Q(1))" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="4.0"/>
    </ScalarVariable>
    <!-- index 74 -->
    <ScalarVariable name="es_washout" valueReference="73" description="Learner 2: coefficient beta in (0, 1] of the washout high-pass filter on ln(Q/Q(1))" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 75 -->
    <ScalarVariable name="es_frequency_margin" valueReference="74" description="Learner 2 (rad per cycle): refuse dither frequencies whose aliases, or sums/differences of two, come closer than this to a third" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 76 -->
    <ScalarVariable name="ls_window" valueReference="75" description="Learner 3: number of past cycles in the least-squares gradient (5..64)" causality="parameter" variability="fixed" initial="exact">
      <Integer min="5" max="64" start="8"/>
    </ScalarVariable>
    <!-- index 77 -->
    <ScalarVariable name="ls_step" valueReference="76" description="Learner 3: initial trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="2.0"/>
    </ScalarVariable>
    <!-- index 78 -->
    <ScalarVariable name="ls_step_max" valueReference="77" description="Learner 3: largest trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="4.0"/>
    </ScalarVariable>
    <!-- index 79 -->
    <ScalarVariable name="ls_step_min" valueReference="78" description="Learner 3: smallest trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.02"/>
    </ScalarVariable>
    <!-- index 80 -->
    <ScalarVariable name="ls_grow" valueReference="79" description="Learner 3: trust radius factor after a step that achieved at least half the decrease of ln Q its linear model predicted" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="2.0"/>
    </ScalarVariable>
    <!-- index 81 -->
    <ScalarVariable name="ls_shrink" valueReference="80" description="Learner 3: trust radius factor after a step that achieved less than a tenth of the predicted decrease" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.5"/>
    </ScalarVariable>
    <!-- index 82 -->
    <ScalarVariable name="ls_dither" valueReference="81" description="Learner 3: amplitude of the orthogonal +-1 dither in ln(gain)" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.3"/>
    </ScalarVariable>
    <!-- index 83 -->
    <ScalarVariable name="ls_dither_floor" valueReference="82" description="Learner 3: the dither is ls_dither max(floor, min(1, sqrt(best Q/Q(1)))), at most the trust radius" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" start="0.1"/>
    </ScalarVariable>
    <!-- index 84 -->
    <ScalarVariable name="external_gains" valueReference="83" description="Gains set from outside: at initialization and at every cycle start apply K1_external..k_external (through the safeguard); the learner does not learn" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="false"/>
    </ScalarVariable>
    <!-- index 85 -->
    <ScalarVariable name="K1_external" valueReference="84" description="External K1 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact">
      <Real unit="1/s3" start="-500.0"/>
    </ScalarVariable>
    <!-- index 86 -->
    <ScalarVariable name="K2_external" valueReference="85" description="External K2 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact">
      <Real unit="1/s2" start="-125.0"/>
    </ScalarVariable>
    <!-- index 87 -->
    <ScalarVariable name="K3_external" valueReference="86" description="External K3 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact">
      <Real unit="1/s" start="-26.0"/>
    </ScalarVariable>
    <!-- index 88 -->
    <ScalarVariable name="k_external" valueReference="87" description="External k for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact">
      <Real unit="1" start="1.0"/>
    </ScalarVariable>
    <!-- index 89 -->
    <ScalarVariable name="K1_centre" valueReference="88" description="Learners 2, 3: dither-free centre of K1 (the learned gain); else K1" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s3"/>
    </ScalarVariable>
    <!-- index 90 -->
    <ScalarVariable name="K2_centre" valueReference="89" description="Learners 2, 3: dither-free centre of K2; else K2" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s2"/>
    </ScalarVariable>
    <!-- index 91 -->
    <ScalarVariable name="K3_centre" valueReference="90" description="Learners 2, 3: dither-free centre of K3; else K3" causality="output" variability="continuous" initial="calculated">
      <Real unit="1/s"/>
    </ScalarVariable>
    <!-- index 92 -->
    <ScalarVariable name="k_centre" valueReference="91" description="Learners 2, 3: dither-free centre of k; else k" causality="output" variability="continuous" initial="calculated">
      <Real unit="1"/>
    </ScalarVariable>
    <!-- index 93 -->
    <ScalarVariable name="sampled_margin" valueReference="92" description="Safeguard, sampled-data part: refuse gains whose fastest error pole (the robust term at its largest bound along the reference) times the communication step h exceeds this; 0: Routh-Hurwitz only. Measured at h = 1e-4 s: Q 15x worse at 1.9, the gap closes at 3.2" causality="parameter" variability="fixed" initial="exact">
      <Real unit="1" min="0.0" start="0.5"/>
    </ScalarVariable>
    <!-- index 94 -->
    <ScalarVariable name="ls_probe" valueReference="93" description="Learner 3: run the second cycle at the centre of the theta box (one space-filling point) before the local search" causality="parameter" variability="fixed" initial="exact">
      <Boolean start="true"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="40" dependencies="35 36 37 38"/>
      <Unknown index="41" dependencies=""/>
      <Unknown index="42" dependencies=""/>
      <Unknown index="43" dependencies=""/>
      <Unknown index="44" dependencies=""/>
      <Unknown index="45" dependencies=""/>
      <Unknown index="46" dependencies=""/>
      <Unknown index="47" dependencies="35"/>
      <Unknown index="48" dependencies="36"/>
      <Unknown index="49" dependencies="37"/>
      <Unknown index="50" dependencies=""/>
      <Unknown index="51" dependencies=""/>
      <Unknown index="52" dependencies=""/>
      <Unknown index="53" dependencies=""/>
      <Unknown index="54" dependencies=""/>
      <Unknown index="55" dependencies=""/>
      <Unknown index="56" dependencies=""/>
      <Unknown index="57" dependencies=""/>
      <Unknown index="58" dependencies=""/>
      <Unknown index="59" dependencies=""/>
      <Unknown index="60" dependencies=""/>
      <Unknown index="89" dependencies=""/>
      <Unknown index="90" dependencies=""/>
      <Unknown index="91" dependencies=""/>
      <Unknown index="92" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="47"/>
      <Unknown index="48"/>
      <Unknown index="49"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="52"/>
      <Unknown index="53"/>
      <Unknown index="54"/>
      <Unknown index="55"/>
      <Unknown index="56"/>
      <Unknown index="57"/>
      <Unknown index="58"/>
      <Unknown index="59"/>
      <Unknown index="60"/>
      <Unknown index="89"/>
      <Unknown index="90"/>
      <Unknown index="91"/>
      <Unknown index="92"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
