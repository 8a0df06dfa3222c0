/* FMI 2.0 functions exported model-exchange FMUs do not support: each returns fmi2Error (3).
 * Compiled without the FMI headers: only the exported names and the int result matter. */
#define UNSUPPORTED(name) int name(void) { return 3; }
UNSUPPORTED(fmi2GetInteger) UNSUPPORTED(fmi2GetBoolean) UNSUPPORTED(fmi2GetString)
UNSUPPORTED(fmi2SetInteger) UNSUPPORTED(fmi2SetBoolean) UNSUPPORTED(fmi2SetString)
UNSUPPORTED(fmi2GetDirectionalDerivative) UNSUPPORTED(fmi2SetRealInputDerivatives)
UNSUPPORTED(fmi2GetRealOutputDerivatives) UNSUPPORTED(fmi2DoStep) UNSUPPORTED(fmi2CancelStep)
UNSUPPORTED(fmi2GetStatus) UNSUPPORTED(fmi2GetRealStatus) UNSUPPORTED(fmi2GetIntegerStatus)
UNSUPPORTED(fmi2GetBooleanStatus) UNSUPPORTED(fmi2GetStringStatus)
#ifdef JS_NO_FMU_STATE  /* the reference model-exchange FMU keeps no FMU state */
UNSUPPORTED(fmi2GetFMUstate) UNSUPPORTED(fmi2SetFMUstate) UNSUPPORTED(fmi2FreeFMUstate)
UNSUPPORTED(fmi2SerializedFMUstateSize) UNSUPPORTED(fmi2SerializeFMUstate) UNSUPPORTED(fmi2DeSerializeFMUstate)
#endif
