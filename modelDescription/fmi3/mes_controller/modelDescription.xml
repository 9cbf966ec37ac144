<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="mes_controller" instantiationToken="{5c2cfacf-2c79-6f96-712c-79da8fe447b7}" description="Robust input-output linearizing controller of the electromagnetic actuator with gains auto-tuned cycle after cycle by multi-parametric extremum seeking (Benosman, CDC 2015)" author="MES auto-tuning project" version="0.1.0" generationTool="fmi3-slave 0.1.0" variableNamingConvention="flat">
  <ModelExchange modelIdentifier="mes_controller" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" needsCompletedIntegratorStep="true" providesEvaluateDiscreteStates="false"/>
  <CoSimulation modelIdentifier="mes_controller" canGetAndSetFMUState="true" canSerializeFMUState="true" providesDirectionalDerivatives="false" providesAdjointDerivatives="false" providesPerElementDependencies="false" canHandleVariableCommunicationStepSize="true" maxOutputDerivativeOrder="2" providesIntermediateUpdate="false" mightReturnEarlyFromDoStep="false" canReturnEarlyAfterIntermediateUpdate="false" hasEventMode="true" providesEvaluateDiscreteStates="false"/>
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
    <Category name="logStatusWarning" description="Calls that returned fmi3Warning"/>
    <Category name="logStatusDiscard" description="Calls that returned fmi3Discard: the physics left its valid domain"/>
    <Category name="logStatusError" description="Calls that returned fmi3Error: illegal calls and bad arguments, with the reason"/>
    <Category name="logStatusFatal" description="Calls that returned fmi3Fatal"/>
    <Category name="logAll" description="Every message"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="1.0" tolerance="1e-10" stepSize="1e-5"/>
  <ModelVariables>
    <Float64 name="mass" valueReference="0" description="Armature mass m of the nominal model" causality="parameter" variability="fixed" initial="exact" unit="kg" min="0.0" start="0.27"/>
    <Float64 name="coil_resistance" valueReference="1" description="Coil resistance R of the nominal model" causality="parameter" variability="fixed" initial="exact" unit="Ohm" min="0.0" start="6.0"/>
    <Float64 name="damping" valueReference="2" description="Damping coefficient eta of the nominal model" causality="parameter" variability="fixed" initial="exact" unit="kg/s" start="7.53"/>
    <Float64 name="spring_stiffness" valueReference="3" description="Spring stiffness k of the nominal model, 158 N/mm" causality="parameter" variability="fixed" initial="exact" unit="N/m" start="158000.0"/>
    <Float64 name="spring_rest_position" valueReference="4" description="Rest position x0 of the spring in the nominal model" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.008"/>
    <Float64 name="coil_a" valueReference="5" description="Coil constant a of the nominal model" causality="parameter" variability="fixed" initial="exact" unit="N.m2/A2" min="0.0" start="1.496e-5"/>
    <Float64 name="coil_b" valueReference="6" description="Coil constant b of the nominal model" causality="parameter" variability="fixed" initial="exact" unit="m" min="0.0" start="4e-5"/>
    <Float64 name="delta_stiffness_max" valueReference="7" description="Bound on |true - nominal stiffness|, in the uncertainty bound d2" causality="parameter" variability="fixed" initial="exact" unit="N/m" min="0.0" start="0.0"/>
    <Float64 name="delta_damping_max" valueReference="8" description="Bound on |true - nominal damping|, in the uncertainty bound d2" causality="parameter" variability="fixed" initial="exact" unit="kg/s" min="0.0" start="0.0"/>
    <Float64 name="cycle_time" valueReference="9" description="Duration t_f of the reference motion (one cycle), 1 ms to 1e4 s: the reference&apos;s jerk and the voltage grow as 1/t_f^3 (about 620 V at 1 ms with the default stroke)" causality="parameter" variability="fixed" initial="exact" unit="s" min="0.001" max="10000.0" start="1.0"/>
    <Float64 name="stroke" valueReference="10" description="Final position x_f of the reference" causality="parameter" variability="fixed" initial="exact" unit="m" start="0.0005"/>
    <Float64 name="K1_nominal" valueReference="11" description="Nominal gain K1 (on z1)" causality="parameter" variability="fixed" initial="exact" unit="1/s3" start="-500.0"/>
    <Float64 name="K2_nominal" valueReference="12" description="Nominal gain K2 (on z2)" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="-125.0"/>
    <Float64 name="K3_nominal" valueReference="13" description="Nominal gain K3 (on z3)" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="-26.0"/>
    <Float64 name="k_nominal" valueReference="14" description="Nominal robust (Lyapunov reconstruction) gain k &gt; 0" causality="parameter" variability="fixed" initial="exact" unit="1" start="1.0"/>
    <Float64 name="C1" valueReference="15" description="Cost weight on z1 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="500.0"/>
    <Float64 name="C2" valueReference="16" description="Cost weight on z2 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="500.0"/>
    <Float64 name="C3" valueReference="17" description="Cost weight on z3 (scaled by cost_scale)" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="10.0"/>
    <Float64 name="cost_scale" valueReference="18" description="Factor applied to z before weighting: 1000 means z in mm, mm/s, mm/s2, the units the paper&apos;s weights imply" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="1000.0"/>
    <Int32 name="cost_kind" valueReference="19" description="1: terminal cost C1 z1^2 + C2 z2^2 + C3 z3^2 at the cycle end (eq. cost_function_example); 2: integral over the cycle of the same plus C_u u^2 (eq. cost_function2)" causality="parameter" variability="fixed" initial="exact" min="1" max="2" start="1"/>
    <Float64 name="C_u" valueReference="20" description="Weight of u^2 in the integral cost (cost_kind = 2)" causality="parameter" variability="fixed" initial="exact" unit="1/V2" min="0.0" start="0.0"/>
    <Boolean name="learning" valueReference="21" description="Auto-tune the gains; false: the passive controller" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <Int32 name="learner" valueReference="22" description="Learning law: 1 the paper&apos;s MES with its amplitude schedule (default); 2 per-cycle extremum seeking in normalised coordinates theta = ln(K/K_nominal) on ln(Q/Q(1)); 3 window least squares with orthogonal +-1 dithers and a trust-region step" causality="parameter" variability="fixed" initial="exact" min="1" max="3" start="1"/>
    <Boolean name="external_gains" valueReference="23" description="Gains set from outside: at initialization and at every cycle start apply K1_external..k_external (through the safeguard); the learner does not learn" causality="parameter" variability="fixed" initial="exact" start="false"/>
    <Float64 name="K1_external" valueReference="24" description="External K1 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact" unit="1/s3" start="-500.0"/>
    <Float64 name="K2_external" valueReference="25" description="External K2 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact" unit="1/s2" start="-125.0"/>
    <Float64 name="K3_external" valueReference="26" description="External K3 for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact" unit="1/s" start="-26.0"/>
    <Float64 name="k_external" valueReference="27" description="External k for the next cycle (external_gains)" causality="parameter" variability="tunable" initial="exact" unit="1" start="1.0"/>
    <Float64 name="a_K1" valueReference="28" description="Learner 1: dither amplitude of K1" causality="parameter" variability="fixed" initial="exact" unit="1/s3" start="200.0"/>
    <Float64 name="a_K2" valueReference="29" description="Learner 1: dither amplitude of K2" causality="parameter" variability="fixed" initial="exact" unit="1/s2" start="120.0"/>
    <Float64 name="a_K3" valueReference="30" description="Learner 1: dither amplitude of K3" causality="parameter" variability="fixed" initial="exact" unit="1/s" start="20.0"/>
    <Float64 name="a_k" valueReference="31" description="Learner 1: dither amplitude of k" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.2"/>
    <Float64 name="w_K1" valueReference="32" description="Learner 1: dither frequency of K1" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="7.5"/>
    <Float64 name="w_K2" valueReference="33" description="Learner 1: dither frequency of K2" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="5.3"/>
    <Float64 name="w_K3" valueReference="34" description="Learner 1: dither frequency of K3" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="5.1"/>
    <Float64 name="w_k" valueReference="35" description="Learner 1: dither frequency of k" causality="parameter" variability="fixed" initial="exact" unit="rad/s" start="6.1"/>
    <Boolean name="amplitude_schedule" valueReference="36" description="Learner 1: the paper&apos;s amplitude schedule, amplitudes x Q(1)/2 once Q &lt;= Q(1)/2, x Q(1)/3 once Q &lt;= Q(1)/3" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <Int32 name="amplitude_schedule_mode" valueReference="37" description="Learner 1&apos;s schedule factors: 1 the paper&apos;s formula, a Q(1)/2 then a Q(1)/3 (default; a reduction only if Q(1) &lt; 2, the printed a_K3 = 2 Q(1)/3 read as 20 Q(1)/3); 2 a/2 then a/3 whatever the units of Q (a deviation: what the paper&apos;s text says the schedule does)" causality="parameter" variability="fixed" initial="exact" min="1" max="2" start="1"/>
    <Int32 name="mes_integration" valueReference="38" description="Learner 1: 1 during a cycle integrate the MES with Q held at the last finished cycle&apos;s value (causal, default); 2 at a cycle end integrate over the finished cycle with its own Q" causality="parameter" variability="fixed" initial="exact" min="1" max="2" start="1"/>
    <Float64 name="theta_min" valueReference="39" description="Learners 2, 3: lower bound of every ln(gain/nominal)" causality="parameter" variability="fixed" initial="exact" unit="1" max="0.0" start="-2.0"/>
    <Float64 name="theta_max_K1" valueReference="40" description="Learners 2, 3: upper bound of ln(K1/K1_nominal)" causality="parameter" variability="fixed" initial="exact" unit="1" start="6.0"/>
    <Float64 name="theta_max_K2" valueReference="41" description="Learners 2, 3: upper bound of ln(K2/K2_nominal)" causality="parameter" variability="fixed" initial="exact" unit="1" start="7.0"/>
    <Float64 name="theta_max_K3" valueReference="42" description="Learners 2, 3: upper bound of ln(K3/K3_nominal)" causality="parameter" variability="fixed" initial="exact" unit="1" start="5.0"/>
    <Float64 name="theta_max_k" valueReference="43" description="Learners 2, 3: upper bound of ln(k/k_nominal)" causality="parameter" variability="fixed" initial="exact" unit="1" start="4.0"/>
    <Float64 name="es_w_K1" valueReference="44" description="Learner 2: dither frequency of ln K1, in rad per cycle" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.35"/>
    <Float64 name="es_w_K2" valueReference="45" description="Learner 2: dither frequency of ln K2, in rad per cycle" causality="parameter" variability="fixed" initial="exact" unit="1" start="1.15"/>
    <Float64 name="es_w_K3" valueReference="46" description="Learner 2: dither frequency of ln K3, in rad per cycle" causality="parameter" variability="fixed" initial="exact" unit="1" start="1.95"/>
    <Float64 name="es_w_k" valueReference="47" description="Learner 2: dither frequency of ln k, in rad per cycle" causality="parameter" variability="fixed" initial="exact" unit="1" start="2.75"/>
    <Float64 name="es_amplitude" valueReference="48" description="Learner 2: dither amplitude a0 in ln(gain)" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="0.8"/>
    <Float64 name="es_amplitude_floor" valueReference="49" description="Learner 2: the amplitude is a0 max(floor, min(1, sqrt(J))), J the low-passed Q/Q(1)" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="0.3"/>
    <Float64 name="es_gain" valueReference="50" description="Learner 2: centre step per unit of demodulated high-passed ln(Q/Q(1))" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="4.0"/>
    <Float64 name="es_washout" valueReference="51" description="Learner 2: coefficient beta in (0, 1] of the washout high-pass filter on ln(Q/Q(1))" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.3"/>
    <Float64 name="es_frequency_margin" valueReference="52" description="Learner 2: refuse dither frequencies whose aliases, or sums/differences of two, come closer than this to a third (rad per cycle)" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.3"/>
    <Int32 name="ls_window" valueReference="53" description="Learner 3: number of past cycles in the least-squares gradient (5..64)" causality="parameter" variability="fixed" initial="exact" min="5" max="64" start="8"/>
    <Float64 name="ls_step" valueReference="54" description="Learner 3: initial trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact" unit="1" start="2.0"/>
    <Float64 name="ls_step_max" valueReference="55" description="Learner 3: largest trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact" unit="1" start="4.0"/>
    <Float64 name="ls_step_min" valueReference="56" description="Learner 3: smallest trust radius in ln(gain)" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.02"/>
    <Float64 name="ls_grow" valueReference="57" description="Learner 3: trust radius factor after a step that achieved at least half the decrease of ln Q its linear model predicted" causality="parameter" variability="fixed" initial="exact" unit="1" start="2.0"/>
    <Float64 name="ls_shrink" valueReference="58" description="Learner 3: trust radius factor after a step that achieved less than a tenth of the predicted decrease" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.5"/>
    <Float64 name="ls_dither" valueReference="59" description="Learner 3: amplitude of the orthogonal +-1 dither in ln(gain)" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.15"/>
    <Float64 name="ls_dither_floor" valueReference="60" description="Learner 3: the dither is ls_dither max(floor, min(1, sqrt(best Q/Q(1)))), at most the trust radius" causality="parameter" variability="fixed" initial="exact" unit="1" start="0.1"/>
    <Boolean name="ls_probe" valueReference="61" description="Learner 3: run the second cycle at the centre of the theta box (one space-filling point) before the local search" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <Boolean name="safeguard" valueReference="62" description="Never apply gains with a non-Hurwitz s^3 - K3 s^2 - K2 s - K1, k &lt;= 0, beyond sampled_margin or outside the envelope; safeguard_mode says what is applied instead" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <Float64 name="sampled_margin" valueReference="63" description="Safeguard, sampled-data part: refuse gains whose fastest error pole (the robust term at its largest bound along the reference) times the communication step h exceeds this; 0: Routh-Hurwitz only" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="0.5"/>
    <Int32 name="safeguard_mode" valueReference="64" description="What the safeguard applies instead of a refused candidate: 1 the last applied gains (they and Q then stay until a candidate passes); 2 the candidate&apos;s dither shrunk toward the learner&apos;s centre until it passes (else the segment from the nominal gains, else from the last applied ones), so that the gains keep moving with the dither; 3 as 2, and first a centre that has left the set of gains that pass is pulled back inside (anti-windup of the paper&apos;s integrator states: the furthest point that passes from the nominal gains toward it, backed off by a tenth, its k and the candidate&apos;s at least a tenth of the nominal k; the default); gains_fraction says how far" causality="parameter" variability="fixed" initial="exact" min="1" max="3" start="3"/>
    <Boolean name="envelope" valueReference="65" description="Safeguard, physical part: a candidate&apos;s cycle predicted with the nominal model from the reset state must keep the gap b + x above gap_margin and |i| below current_max at the plants of a grid over the uncertainty bounds (the corners and points between along delta_stiffness) where the gains in force keep it" causality="parameter" variability="fixed" initial="exact" start="true"/>
    <Float64 name="gap_margin" valueReference="66" description="Safeguard envelope: the smallest air gap b + x a predicted cycle may reach" causality="parameter" variability="fixed" initial="exact" unit="m" min="0.0" start="1e-5"/>
    <Float64 name="current_max" valueReference="67" description="Safeguard envelope: the largest coil current a predicted cycle may reach" causality="parameter" variability="fixed" initial="exact" unit="A" min="0.0" start="20.0"/>
    <Float64 name="cost_bound" valueReference="68" description="Safeguard envelope, cost part: a candidate&apos;s cycle predicted at each plant of the envelope may cost (cost_kind&apos;s Q) at most cost_bound times what the best finished cycle&apos;s gains (min(Q(1), best Q so far)) are predicted to cost there (at least 1 % of their measured Q); 0: off, else &gt;= 1" causality="parameter" variability="fixed" initial="exact" unit="1" min="0.0" start="2.0"/>
    <Int32 name="coupling" valueReference="69" description="What the master does with u: 4 automatic (default): u held, output derivatives 0, the master&apos;s order (Jacobi or plant first) told by the inputs of the first doSteps, for fixed-step masters of either order with or without input derivatives and an initial exchange; 1 plant first, u&apos;s output derivatives forwarded to the plant&apos;s input derivatives (the project&apos;s masters; more accurate at long steps); 2 Jacobi with u held over the step (libcosim, Ecos, fmpy&apos;s simulate_ssp); 3 plant first with u held" causality="parameter" variability="fixed" initial="exact" min="1" max="4" start="4"/>
    <Int32 name="u_derivative" valueReference="70" description="With coupling 1, the output derivatives of u for the plant&apos;s input extrapolation: 1 quadratic through the voltage predicted along the nominal closed loop over the next step (orders 1 and 2, default); 2 tangent along the nominal closed loop (order 1); 3 backward difference of u over the last step (order 1)" causality="parameter" variability="fixed" initial="exact" min="1" max="3" start="1"/>
    <Float64 name="x" valueReference="71" description="Measured armature position" causality="input" variability="continuous" unit="m" start="1e-5"/>
    <Float64 name="v" valueReference="72" description="Measured armature velocity" causality="input" variability="continuous" unit="m/s" start="0.0001"/>
    <Float64 name="acc" valueReference="73" description="Measured armature acceleration" causality="input" variability="continuous" unit="m/s2" start="-0.002788888889847806"/>
    <Float64 name="i" valueReference="74" description="Measured coil current" causality="input" variability="continuous" unit="A" start="0.649562790022503"/>
    <Int32 name="cycle" valueReference="75" description="Cycle counter, the same on both FMUs: a doStep that sees a new value ends the cycle; the plant integrates that step and resets its state to (x_start, v_start, i_start) at the END of the step, so raise it for the step that ends at the cycle boundary" causality="input" variability="discrete" start="0"/>
    <Float64 name="u" valueReference="76" description="Coil voltage of eq. example_u, within +-10 kV: initialization that gives a voltage beyond (parameters the loop cannot follow, e.g. a huge stroke) is refused with fmi2Error, a step that does is warned about" causality="output" variability="continuous" initial="calculated" unit="V" min="-10000.0" max="10000.0"/>
    <Float64 name="K1" valueReference="77" description="Gain K1 in use this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s3"/>
    <Float64 name="K2" valueReference="78" description="Gain K2 in use this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s2"/>
    <Float64 name="K3" valueReference="79" description="Gain K3 in use this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s"/>
    <Float64 name="k" valueReference="80" description="Robust gain k in use this cycle" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Boolean name="gains_admissible" valueReference="81" description="The gains in use satisfy Theorem 1 (Hurwitz error polynomial, k &gt; 0), whether or not the safeguard is on" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="Q" valueReference="82" description="Cost of the last finished cycle, in the units set by cost_scale (0 before the first)" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Float64 name="Q_first" valueReference="83" description="Q(1), the cost of the first finished cycle (0 before)" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Int32 name="iteration" valueReference="84" description="Number of finished cycles" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="z1" valueReference="85" description="Position tracking error x - x_ref" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="z2" valueReference="86" description="Velocity tracking error v - v_ref" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="z3" valueReference="87" description="Acceleration tracking error acc - a_ref" causality="output" variability="continuous" initial="calculated" unit="m/s2"/>
    <Float64 name="x_ref" valueReference="88" description="Reference position" causality="output" variability="continuous" initial="calculated" unit="m"/>
    <Float64 name="v_ref" valueReference="89" description="Reference velocity" causality="output" variability="continuous" initial="calculated" unit="m/s"/>
    <Float64 name="a_ref" valueReference="90" description="Reference acceleration" causality="output" variability="continuous" initial="calculated" unit="m/s2"/>
    <Float64 name="K1_candidate" valueReference="91" description="K1 the learner proposed for this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s3"/>
    <Float64 name="K2_candidate" valueReference="92" description="K2 the learner proposed for this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s2"/>
    <Float64 name="K3_candidate" valueReference="93" description="K3 the learner proposed for this cycle" causality="output" variability="continuous" initial="calculated" unit="1/s"/>
    <Float64 name="k_candidate" valueReference="94" description="k the learner proposed for this cycle" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Boolean name="gains_rejected" valueReference="95" description="The safeguard refused this cycle&apos;s candidate gains" causality="output" variability="discrete" initial="calculated"/>
    <Int32 name="rejections" valueReference="96" description="Number of cycles whose candidate gains the safeguard refused" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="gains_fraction" valueReference="97" description="How far toward this cycle&apos;s candidate the gains in use are: 1 the candidate itself, 0 the last applied gains kept (safeguard_mode 1 or no point passes), in between the projected point" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Int32 name="amplitude_level" valueReference="98" description="Learner 1&apos;s amplitude schedule: 0 initial, 1 x Q(1)/2, 2 x Q(1)/3" causality="output" variability="discrete" initial="calculated"/>
    <Float64 name="K1_centre" valueReference="99" description="Dither-free centre of K1, the learned gain (learner 1: nominal + its integrator state; 2, 3: the centre); else K1" causality="output" variability="continuous" initial="calculated" unit="1/s3"/>
    <Float64 name="K2_centre" valueReference="100" description="Dither-free centre of K2 (learner 1: nominal + its integrator state; 2, 3: the centre); else K2" causality="output" variability="continuous" initial="calculated" unit="1/s2"/>
    <Float64 name="K3_centre" valueReference="101" description="Dither-free centre of K3 (learner 1: nominal + its integrator state; 2, 3: the centre); else K3" causality="output" variability="continuous" initial="calculated" unit="1/s"/>
    <Float64 name="k_centre" valueReference="102" description="Dither-free centre of k (learner 1: nominal + its integrator state; 2, 3: the centre); else k" causality="output" variability="continuous" initial="calculated" unit="1"/>
    <Float64 name="cost_integral" valueReference="103" description="Integral cost of the running cycle so far (eq. cost_function2; a continuous state in Model Exchange, the trapezoid over the communication steps in Co-Simulation); 0 with cost_kind = 1" causality="local" variability="continuous" initial="calculated" unit="1"/>
    <Float64 name="der(cost_integral)" valueReference="104" description="Time derivative of cost_integral: the integrand C1 z1^2 + C2 z2^2 + C3 z3^2 + C_u u^2 (errors scaled by cost_scale) with cost_kind = 2, 0 with cost_kind = 1" causality="local" variability="continuous" initial="calculated" unit="1/s" derivative="103"/>
    <Clock name="cycle_reset" valueReference="105" description="FMI 3.0: activated by the importer in Event Mode at the end of the step that ends the running cycle (t_f = cycle_time after its start), it ends the cycle there as a new &apos;cycle&apos; input does in that step: the cycle&apos;s cost, the learner&apos;s update, the safeguard&apos;s verdict, the next gains, the reference and the cost restarted, from the inputs as set in the Event Mode (the clock path of the cycle end; the Int32 input &apos;cycle&apos; is the other, for importers without clocks: use one of the two)" causality="input" variability="discrete" canBeDeactivated="false" intervalVariability="triggered"/>
    <Float64 name="time" valueReference="106" description="Simulation time" causality="independent" variability="continuous" unit="s"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="76" dependencies="71 72 73 74 105"/>
    <Output valueReference="77" dependencies="105"/>
    <Output valueReference="78" dependencies="105"/>
    <Output valueReference="79" dependencies="105"/>
    <Output valueReference="80" dependencies="105"/>
    <Output valueReference="81" dependencies="105"/>
    <Output valueReference="82" dependencies="105"/>
    <Output valueReference="83" dependencies="105"/>
    <Output valueReference="84" dependencies="105"/>
    <Output valueReference="85" dependencies="71 105"/>
    <Output valueReference="86" dependencies="72 105"/>
    <Output valueReference="87" dependencies="73 105"/>
    <Output valueReference="88" dependencies="105"/>
    <Output valueReference="89" dependencies="105"/>
    <Output valueReference="90" dependencies="105"/>
    <Output valueReference="91" dependencies="105"/>
    <Output valueReference="92" dependencies="105"/>
    <Output valueReference="93" dependencies="105"/>
    <Output valueReference="94" dependencies="105"/>
    <Output valueReference="95" dependencies="105"/>
    <Output valueReference="96" dependencies="105"/>
    <Output valueReference="97" dependencies="105"/>
    <Output valueReference="98" dependencies="105"/>
    <Output valueReference="99" dependencies="105"/>
    <Output valueReference="100" dependencies="105"/>
    <Output valueReference="101" dependencies="105"/>
    <Output valueReference="102" dependencies="105"/>
    <ContinuousStateDerivative valueReference="104" dependencies="71 72 73 74"/>
    <InitialUnknown valueReference="76"/>
    <InitialUnknown valueReference="77"/>
    <InitialUnknown valueReference="78"/>
    <InitialUnknown valueReference="79"/>
    <InitialUnknown valueReference="80"/>
    <InitialUnknown valueReference="81"/>
    <InitialUnknown valueReference="82"/>
    <InitialUnknown valueReference="83"/>
    <InitialUnknown valueReference="84"/>
    <InitialUnknown valueReference="85"/>
    <InitialUnknown valueReference="86"/>
    <InitialUnknown valueReference="87"/>
    <InitialUnknown valueReference="88"/>
    <InitialUnknown valueReference="89"/>
    <InitialUnknown valueReference="90"/>
    <InitialUnknown valueReference="91"/>
    <InitialUnknown valueReference="92"/>
    <InitialUnknown valueReference="93"/>
    <InitialUnknown valueReference="94"/>
    <InitialUnknown valueReference="95"/>
    <InitialUnknown valueReference="96"/>
    <InitialUnknown valueReference="97"/>
    <InitialUnknown valueReference="98"/>
    <InitialUnknown valueReference="99"/>
    <InitialUnknown valueReference="100"/>
    <InitialUnknown valueReference="101"/>
    <InitialUnknown valueReference="102"/>
    <InitialUnknown valueReference="103" dependencies=""/>
    <InitialUnknown valueReference="104"/>
  </ModelStructure>
</fmiModelDescription>
