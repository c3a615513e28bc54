<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="admire_plant" guid="{9d41c6e2-8b3a-4f57-b0c4-3e6a5d2f8a02}" description="Discrete-time linear ADMIRE aircraft model (Ts = 0.01 s) with ADMIRE's actuators (20 rad/s servo, rate and position limits), surface fault injection and disturbance" generationTool="rftca" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="admire_plant" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>
  <UnitDefinitions>
    <Unit name="deg">
      <BaseUnit rad="1" factor="0.017453292519943295"/>
    </Unit>
    <Unit name="deg/s">
      <BaseUnit rad="1" s="-1" factor="0.017453292519943295"/>
    </Unit>
    <Unit name="s">
      <BaseUnit s="1"/>
    </Unit>
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusWarning" description="Warnings: an input was adjusted or a step degraded"/>
    <Category name="logStatusError" description="Errors: a call was refused, with the reason"/>
    <Category name="logStatusFatal" description="Fatal errors: a panic was contained"/>
    <Category name="logEvents" description="Instance life cycle and parameter changes"/>
    <Category name="logAll" description="Everything above"/>
  </LogCategories>
  <DefaultExperiment startTime="0" stopTime="50" stepSize="0.01"/>
  <ModelVariables>
    <!-- index 1 -->
    <ScalarVariable name="u[1]" valueReference="0" causality="input" variability="continuous" description="deflection of the right canard δrc">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="u[2]" valueReference="1" causality="input" variability="continuous" description="deflection of the left canard δlc">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="u[3]" valueReference="2" causality="input" variability="continuous" description="deflection of the right outer elevon δroe">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="u[4]" valueReference="3" causality="input" variability="continuous" description="deflection of the right inner elevon δrie">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="u[5]" valueReference="4" causality="input" variability="continuous" description="deflection of the left inner elevon δlie">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="u[6]" valueReference="5" causality="input" variability="continuous" description="deflection of the left outer elevon δloe">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="u[7]" valueReference="6" causality="input" variability="continuous" description="deflection of the rudder δr">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="alpha" valueReference="7" causality="output" variability="discrete" initial="calculated" description="angle of attack α">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="beta" valueReference="8" causality="output" variability="discrete" initial="calculated" description="sideslip angle β">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="p" valueReference="9" causality="output" variability="discrete" initial="calculated" description="roll rate p">
      <Real unit="deg/s"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="q" valueReference="10" causality="output" variability="discrete" initial="calculated" description="pitch rate q">
      <Real unit="deg/s"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="r" valueReference="11" causality="output" variability="discrete" initial="calculated" description="yaw rate r">
      <Real unit="deg/s"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="eff[1]" valueReference="12" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the right canard δrc (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="eff[2]" valueReference="13" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the left canard δlc (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="eff[3]" valueReference="14" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the right outer elevon δroe (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="eff[4]" valueReference="15" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the right inner elevon δrie (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="eff[5]" valueReference="16" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the left inner elevon δlie (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="eff[6]" valueReference="17" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the left outer elevon δloe (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="eff[7]" valueReference="18" causality="output" variability="discrete" initial="calculated" description="true effectiveness of the rudder δr (an ideal fault detector)">
      <Real/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="delta[1]" valueReference="27" causality="output" variability="discrete" initial="calculated" description="position of the right canard δrc (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[1] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="delta[2]" valueReference="28" causality="output" variability="discrete" initial="calculated" description="position of the left canard δlc (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[2] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="delta[3]" valueReference="29" causality="output" variability="discrete" initial="calculated" description="position of the right outer elevon δroe (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[3] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="delta[4]" valueReference="30" causality="output" variability="discrete" initial="calculated" description="position of the right inner elevon δrie (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[4] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="delta[5]" valueReference="31" causality="output" variability="discrete" initial="calculated" description="position of the left inner elevon δlie (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[5] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="delta[6]" valueReference="32" causality="output" variability="discrete" initial="calculated" description="position of the left outer elevon δloe (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[6] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="delta[7]" valueReference="33" causality="output" variability="discrete" initial="calculated" description="position of the rudder δr (the servo state: neutral at start, after doStep the position applied in that step; ideal actuators: u[7] within the limits)">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="w_variance" valueReference="19" causality="parameter" variability="fixed" initial="exact" description="variance of the disturbance w ~ N(0, σ²)">
      <Real start="0.3"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="theta[1]" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ1 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="theta[2]" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ2 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="theta[3]" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ3 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="theta[4]" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ4 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="theta[5]" valueReference="24" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ5 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="theta[6]" valueReference="25" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ6 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="theta[7]" valueReference="26" causality="parameter" variability="fixed" initial="exact" description="true uncertainty θ7 of B(Θ) = B + Σ θᵢBᵢ">
      <Real start="0"/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="fault_case" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="fault case: 0 none, 1 (t > 6.5 s: f4 = 0, f7 = 0.8), 2 (t > 8.5 s: f6 = 0, f7 = 0.7)">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="seed" valueReference="1" causality="parameter" variability="fixed" initial="exact" description="disturbance seed (≥ 0)">
      <Integer start="1"/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="rate_limits" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="rate limits: |δ(k+1) − δ(k)| ≤ rate·Ts (false and actuator_lag false: the paper's ideal actuators)">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="actuator_lag" valueReference="1" causality="parameter" variability="fixed" initial="exact" description="first-order servo δ(k+1) = a δ(k) + (1 − a) u(k), a = exp(−ω Ts), ω = 20 rad/s (false: δ follows u at once)">
      <Boolean start="true"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="8" dependencies=""/>
      <Unknown index="9" dependencies=""/>
      <Unknown index="10" dependencies=""/>
      <Unknown index="11" dependencies=""/>
      <Unknown index="12" dependencies=""/>
      <Unknown index="13" dependencies=""/>
      <Unknown index="14" dependencies=""/>
      <Unknown index="15" dependencies=""/>
      <Unknown index="16" dependencies=""/>
      <Unknown index="17" dependencies=""/>
      <Unknown index="18" dependencies=""/>
      <Unknown index="19" dependencies=""/>
      <Unknown index="20" dependencies=""/>
      <Unknown index="21" dependencies=""/>
      <Unknown index="22" dependencies=""/>
      <Unknown index="23" dependencies=""/>
      <Unknown index="24" dependencies=""/>
      <Unknown index="25" dependencies=""/>
      <Unknown index="26" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
