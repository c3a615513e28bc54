<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="rftca_controller" guid="{5b0e7a3c-2f4d-4c8e-9a61-7d2b1e0c9f01}" description="Robust virtual controller (LMI) and robust fault-tolerant control allocation (Cui, Yang &amp; Liu 2015) for the ADMIRE aircraft" generationTool="rftca" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="rftca_controller" canHandleVariableCommunicationStepSize="true" canNotUseMemoryManagementFunctions="true" canBeInstantiatedOnlyOncePerProcess="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>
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
    <ScalarVariable name="alpha" valueReference="0" causality="input" variability="continuous" description="angle of attack α">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 2 -->
    <ScalarVariable name="beta" valueReference="1" causality="input" variability="continuous" description="sideslip angle β">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 3 -->
    <ScalarVariable name="p" valueReference="2" causality="input" variability="continuous" description="roll rate p">
      <Real start="0" unit="deg/s"/>
    </ScalarVariable>
    <!-- index 4 -->
    <ScalarVariable name="q" valueReference="3" causality="input" variability="continuous" description="pitch rate q">
      <Real start="0" unit="deg/s"/>
    </ScalarVariable>
    <!-- index 5 -->
    <ScalarVariable name="r" valueReference="4" causality="input" variability="continuous" description="yaw rate r">
      <Real start="0" unit="deg/s"/>
    </ScalarVariable>
    <!-- index 6 -->
    <ScalarVariable name="alpha_ref" valueReference="5" causality="input" variability="continuous" description="reference for α">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 7 -->
    <ScalarVariable name="beta_ref" valueReference="6" causality="input" variability="continuous" description="reference for β">
      <Real start="0" unit="deg"/>
    </ScalarVariable>
    <!-- index 8 -->
    <ScalarVariable name="p_ref" valueReference="7" causality="input" variability="continuous" description="reference for p">
      <Real start="0" unit="deg/s"/>
    </ScalarVariable>
    <!-- index 9 -->
    <ScalarVariable name="eff[1]" valueReference="8" causality="input" variability="continuous" description="estimated effectiveness of the right canard δrc, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 10 -->
    <ScalarVariable name="eff[2]" valueReference="9" causality="input" variability="continuous" description="estimated effectiveness of the left canard δlc, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 11 -->
    <ScalarVariable name="eff[3]" valueReference="10" causality="input" variability="continuous" description="estimated effectiveness of the right outer elevon δroe, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 12 -->
    <ScalarVariable name="eff[4]" valueReference="11" causality="input" variability="continuous" description="estimated effectiveness of the right inner elevon δrie, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 13 -->
    <ScalarVariable name="eff[5]" valueReference="12" causality="input" variability="continuous" description="estimated effectiveness of the left inner elevon δlie, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 14 -->
    <ScalarVariable name="eff[6]" valueReference="13" causality="input" variability="continuous" description="estimated effectiveness of the left outer elevon δloe, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 15 -->
    <ScalarVariable name="eff[7]" valueReference="14" causality="input" variability="continuous" description="estimated effectiveness of the rudder δr, in [0, 1] (1 healthy, 0 lost)">
      <Real start="1"/>
    </ScalarVariable>
    <!-- index 16 -->
    <ScalarVariable name="u[1]" valueReference="15" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the right canard δrc">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 17 -->
    <ScalarVariable name="u[2]" valueReference="16" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the left canard δlc">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 18 -->
    <ScalarVariable name="u[3]" valueReference="17" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the right outer elevon δroe">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 19 -->
    <ScalarVariable name="u[4]" valueReference="18" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the right inner elevon δrie">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 20 -->
    <ScalarVariable name="u[5]" valueReference="19" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the left inner elevon δlie">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 21 -->
    <ScalarVariable name="u[6]" valueReference="20" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the left outer elevon δloe">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 22 -->
    <ScalarVariable name="u[7]" valueReference="21" causality="output" variability="discrete" initial="calculated" description="commanded deflection of the rudder δr">
      <Real unit="deg"/>
    </ScalarVariable>
    <!-- index 23 -->
    <ScalarVariable name="d_des[1]" valueReference="22" causality="output" variability="discrete" initial="calculated" description="desired roll moment d_des = K x + Kref r">
      <Real/>
    </ScalarVariable>
    <!-- index 24 -->
    <ScalarVariable name="d_des[2]" valueReference="23" causality="output" variability="discrete" initial="calculated" description="desired pitch moment d_des = K x + Kref r">
      <Real/>
    </ScalarVariable>
    <!-- index 25 -->
    <ScalarVariable name="d_des[3]" valueReference="24" causality="output" variability="discrete" initial="calculated" description="desired yaw moment d_des = K x + Kref r">
      <Real/>
    </ScalarVariable>
    <!-- index 26 -->
    <ScalarVariable name="lambda" valueReference="25" causality="output" variability="discrete" initial="calculated" description="squared worst-case moment residual of u over ‖θ‖ ≤ ρ">
      <Real/>
    </ScalarVariable>
    <!-- index 27 -->
    <ScalarVariable name="rho" valueReference="26" causality="parameter" variability="tunable" initial="exact" description="uncertainty bound ρ on ‖θ‖₂">
      <Real start="0.1"/>
    </ScalarVariable>
    <!-- index 28 -->
    <ScalarVariable name="Ts" valueReference="27" causality="parameter" variability="fixed" initial="exact" description="control sample time (the model and gains are designed for 0.01 s)">
      <Real start="0.01" unit="s"/>
    </ScalarVariable>
    <!-- index 29 -->
    <ScalarVariable name="alloc_status" valueReference="0" causality="output" variability="discrete" initial="calculated" description="allocation status: 0 optimal, 1 inaccurate, 2 fallback">
      <Integer/>
    </ScalarVariable>
    <!-- index 30 -->
    <ScalarVariable name="allocator" valueReference="1" causality="parameter" variability="tunable" initial="exact" description="allocation method: 0 rftca (fast exact solver), 1 pinv, 2 cgi, 3 wls, 4 rlsca, 5 rftca-sdp (the clarabel SDP reference)">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- index 31 -->
    <ScalarVariable name="rate_limits" valueReference="0" causality="parameter" variability="fixed" initial="exact" description="rate-limited allocation: u(k) within u(k-1) ± rate·Ts (u(-1) = neutral); false: the paper's ideal actuators">
      <Boolean start="true"/>
    </ScalarVariable>
    <!-- index 32 -->
    <ScalarVariable name="eff_hat[1]" valueReference="28" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the right canard δrc, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 33 -->
    <ScalarVariable name="eff_hat[2]" valueReference="29" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the left canard δlc, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 34 -->
    <ScalarVariable name="eff_hat[3]" valueReference="30" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the right outer elevon δroe, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 35 -->
    <ScalarVariable name="eff_hat[4]" valueReference="31" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the right inner elevon δrie, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 36 -->
    <ScalarVariable name="eff_hat[5]" valueReference="32" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the left inner elevon δlie, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 37 -->
    <ScalarVariable name="eff_hat[6]" valueReference="33" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the left outer elevon δloe, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 38 -->
    <ScalarVariable name="eff_hat[7]" valueReference="34" causality="output" variability="discrete" initial="calculated" description="on-board estimate of the effectiveness of the rudder δr, in [0, 1] (1 with fdi off)">
      <Real/>
    </ScalarVariable>
    <!-- index 39 -->
    <ScalarVariable name="fault_flags" valueReference="2" causality="output" variability="discrete" initial="calculated" description="bit i-1 set when surface i is declared faulty by the on-board detector (0 with fdi off)">
      <Integer/>
    </ScalarVariable>
    <!-- index 40 -->
    <ScalarVariable name="fdi" valueReference="1" causality="parameter" variability="fixed" initial="exact" description="on-board fault detection and effectiveness estimation: the eff[i] inputs are ignored and the allocator gets eff_hat and the declared surfaces' offsets; false: the allocator gets eff[i]">
      <Boolean start="false"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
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
      <Unknown index="29" dependencies=""/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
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
      <Unknown index="29" dependencies=""/>
      <Unknown index="32" dependencies=""/>
      <Unknown index="33" dependencies=""/>
      <Unknown index="34" dependencies=""/>
      <Unknown index="35" dependencies=""/>
      <Unknown index="36" dependencies=""/>
      <Unknown index="37" dependencies=""/>
      <Unknown index="38" dependencies=""/>
      <Unknown index="39" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
