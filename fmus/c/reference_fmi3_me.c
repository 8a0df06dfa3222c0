/* A minimal FMI 3.0 model-exchange FMU around the bouncing ball of reference_ball.h (value reference
 * NVR is time). Compiled with fmpy's FMI headers. */
#include "fmi3Functions.h"
#include "reference_ball.h"

typedef Ball Inst;

const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean vis,
        fmi3Boolean log, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage) {
    (void)name; (void)res; (void)vis; (void)log; (void)env; (void)logMessage;
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) return NULL;
    Inst* i = (Inst*)malloc(sizeof(Inst));
    if (i) ball_reset(i);
    return i;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 t0,
        fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop; ((Inst*)c)->time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { ball_start((Inst*)c); ((Inst*)c)->mode = MODE_EVENT; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { ball_reset((Inst*)c); return fmi3OK; }
fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) {
        if (vr[k] == NVR) { v[k] = ((Inst*)c)->time; continue; }
        if (!ball_get((Inst*)c, vr[k], &v[k])) return fmi3Error;
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; k++) if (!ball_set((Inst*)c, vr[k], v[k])) return fmi3Error;
    return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance c) { ((Inst*)c)->mode = MODE_EVENT; return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean* needUpdate, fmi3Boolean* terminate,
        fmi3Boolean* nominalsChanged, fmi3Boolean* valuesChanged, fmi3Boolean* nextDefined, fmi3Float64* nextTime) {
    int defined;
    double next;
    *valuesChanged = ball_event((Inst*)c, &defined, &next) ? fmi3True : fmi3False;
    *needUpdate = fmi3False; *nominalsChanged = fmi3False;
    *terminate = ball_terminates((Inst*)c) ? fmi3True : fmi3False;
    *nextDefined = defined ? fmi3True : fmi3False;
    *nextTime = next;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { ((Inst*)c)->mode = MODE_CONTINUOUS; return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSet, fmi3Boolean* enter, fmi3Boolean* term) {
    (void)noSet;
    *term = fmi3False;
    *enter = ball_step_completed((Inst*)c) ? fmi3True : fmi3False;
    return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) { ((Inst*)c)->time = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    if (n != 2) return fmi3Error;
    ball_set_states((Inst*)c, x); return fmi3OK;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n) {
    Inst* i = (Inst*)c; if (n != 2) return fmi3Error;
    ball_derivatives(i); dx[0] = i->r[VR_DER_H]; dx[1] = i->r[VR_DER_V]; return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    if (n != 1) return fmi3Error;
    z[0] = ((Inst*)c)->r[VR_H]; return fmi3OK;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    if (n != 2) return fmi3Error;
    ball_get_states((Inst*)c, x); return fmi3OK;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    (void)c; for (size_t k = 0; k < n; k++) x[k] = 1.0; return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t* n) { (void)c; *n = 1; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t* n) { (void)c; *n = 2; return fmi3OK; }
