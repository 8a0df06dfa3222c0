/* FMI 3.0 functions our FMUs (exported and reference) do not support: each returns fmi3Error (3).
 * Compiled without the FMI headers: only the exported names and the int result matter. */
#define UNSUPPORTED(name) int name(void) { return 3; }
#define NOTHING(name) void* name(void) { return 0; }
#ifdef JS_FMI3_ME  /* the reference model-exchange FMU implements these, and has no co-simulation */
#define MODEL_EXCHANGE(name)
#define MODEL_EXCHANGE_NOTHING(name)
NOTHING(fmi3InstantiateCoSimulation) UNSUPPORTED(fmi3DoStep) UNSUPPORTED(fmi3EnterStepMode)
UNSUPPORTED(fmi3GetFMUState) UNSUPPORTED(fmi3SetFMUState) UNSUPPORTED(fmi3FreeFMUState)
UNSUPPORTED(fmi3SerializedFMUStateSize) UNSUPPORTED(fmi3SerializeFMUState) UNSUPPORTED(fmi3DeserializeFMUState)
#else
#define MODEL_EXCHANGE(name) UNSUPPORTED(name)
#define MODEL_EXCHANGE_NOTHING(name) NOTHING(name)
#endif
#ifdef JS_TYPED_IO  /* the reference FMUs implement Int32, Int64, UInt64 and Boolean variables */
#define TYPED_IO(name)
#else
#define TYPED_IO(name) UNSUPPORTED(name)
#endif
MODEL_EXCHANGE_NOTHING(fmi3InstantiateModelExchange) NOTHING(fmi3InstantiateScheduledExecution)
MODEL_EXCHANGE(fmi3EnterEventMode)
UNSUPPORTED(fmi3GetFloat32) UNSUPPORTED(fmi3GetInt8) UNSUPPORTED(fmi3GetUInt8)
UNSUPPORTED(fmi3GetInt16) UNSUPPORTED(fmi3GetUInt16) TYPED_IO(fmi3GetInt32)
UNSUPPORTED(fmi3GetUInt32) TYPED_IO(fmi3GetInt64) TYPED_IO(fmi3GetUInt64)
TYPED_IO(fmi3GetBoolean) UNSUPPORTED(fmi3GetString) UNSUPPORTED(fmi3GetBinary)
UNSUPPORTED(fmi3GetClock) UNSUPPORTED(fmi3SetFloat32) UNSUPPORTED(fmi3SetInt8)
UNSUPPORTED(fmi3SetUInt8) UNSUPPORTED(fmi3SetInt16) UNSUPPORTED(fmi3SetUInt16)
TYPED_IO(fmi3SetInt32) UNSUPPORTED(fmi3SetUInt32) TYPED_IO(fmi3SetInt64)
TYPED_IO(fmi3SetUInt64) TYPED_IO(fmi3SetBoolean) UNSUPPORTED(fmi3SetString)
UNSUPPORTED(fmi3SetBinary) UNSUPPORTED(fmi3SetClock)
UNSUPPORTED(fmi3GetNumberOfVariableDependencies) UNSUPPORTED(fmi3GetVariableDependencies)
UNSUPPORTED(fmi3GetDirectionalDerivative)
UNSUPPORTED(fmi3GetAdjointDerivative) UNSUPPORTED(fmi3EnterConfigurationMode)
UNSUPPORTED(fmi3ExitConfigurationMode) UNSUPPORTED(fmi3GetIntervalDecimal)
UNSUPPORTED(fmi3GetIntervalFraction) UNSUPPORTED(fmi3GetShiftDecimal)
UNSUPPORTED(fmi3GetShiftFraction) UNSUPPORTED(fmi3SetIntervalDecimal)
UNSUPPORTED(fmi3SetIntervalFraction) UNSUPPORTED(fmi3SetShiftDecimal)
UNSUPPORTED(fmi3SetShiftFraction) UNSUPPORTED(fmi3EvaluateDiscreteStates)
MODEL_EXCHANGE(fmi3UpdateDiscreteStates) MODEL_EXCHANGE(fmi3EnterContinuousTimeMode)
MODEL_EXCHANGE(fmi3CompletedIntegratorStep) MODEL_EXCHANGE(fmi3SetTime)
MODEL_EXCHANGE(fmi3SetContinuousStates) MODEL_EXCHANGE(fmi3GetContinuousStateDerivatives)
MODEL_EXCHANGE(fmi3GetEventIndicators) MODEL_EXCHANGE(fmi3GetContinuousStates)
MODEL_EXCHANGE(fmi3GetNominalsOfContinuousStates) MODEL_EXCHANGE(fmi3GetNumberOfEventIndicators)
MODEL_EXCHANGE(fmi3GetNumberOfContinuousStates) UNSUPPORTED(fmi3GetOutputDerivatives)
UNSUPPORTED(fmi3ActivateModelPartition)
