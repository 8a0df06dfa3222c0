/* FMI 2.0 functions our co-simulation FMUs (exported and reference) do not support: each returns fmi2Error (3).
 * Compiled without the FMI headers: only the exported names and the int result matter. */
#define UNSUPPORTED(name) int name(void) { return 3; }
#ifndef JS_TYPED_IO  /* the reference FMUs implement integer and boolean variables */
UNSUPPORTED(fmi2GetInteger) UNSUPPORTED(fmi2GetBoolean) UNSUPPORTED(fmi2SetInteger) UNSUPPORTED(fmi2SetBoolean)
#endif
UNSUPPORTED(fmi2GetString) UNSUPPORTED(fmi2SetString)
UNSUPPORTED(fmi2GetDirectionalDerivative) UNSUPPORTED(fmi2SetRealInputDerivatives)
UNSUPPORTED(fmi2GetRealOutputDerivatives) UNSUPPORTED(fmi2CancelStep)
UNSUPPORTED(fmi2EnterEventMode) UNSUPPORTED(fmi2NewDiscreteStates)
UNSUPPORTED(fmi2EnterContinuousTimeMode) UNSUPPORTED(fmi2CompletedIntegratorStep)
UNSUPPORTED(fmi2SetTime) UNSUPPORTED(fmi2SetContinuousStates) UNSUPPORTED(fmi2GetDerivatives)
UNSUPPORTED(fmi2GetEventIndicators) UNSUPPORTED(fmi2GetContinuousStates)
UNSUPPORTED(fmi2GetNominalsOfContinuousStates)
