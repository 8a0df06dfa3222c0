/* A minimal FMI 2.0 model-exchange FMU around the bouncing ball of reference_ball.h (built by
 * fmus/reference_fmus.py for the importer's tests). Compiled with fmpy's FMI headers. */
#include "fmi2Functions.h"
#include "reference_ball.h"

typedef Ball Inst;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)name; (void)res; (void)cb; (void)vis; (void)log;
    if (type != fmi2ModelExchange || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Inst* i = (Inst*)malloc(sizeof(Inst));
    if (i) ball_reset(i);
    return i;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop; ((Inst*)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ball_start((Inst*)c); ((Inst*)c)->mode = MODE_EVENT; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { ball_reset((Inst*)c); return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (!ball_get((Inst*)c, vr[k], &v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    for (size_t k = 0; k < n; k++) if (!ball_set((Inst*)c, vr[k], v[k])) return fmi2Error;
    return fmi2OK;
}
fmi2Status fmi2EnterEventMode(fmi2Component c) { ((Inst*)c)->mode = MODE_EVENT; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* e) {
    int next_defined;
    double next_time;
    memset(e, 0, sizeof(*e));
    e->valuesOfContinuousStatesChanged = ball_event((Inst*)c, &next_defined, &next_time) ? fmi2True : fmi2False;
    e->nextEventTimeDefined = next_defined ? fmi2True : fmi2False;
    e->terminateSimulation = ball_terminates((Inst*)c) ? fmi2True : fmi2False;
    e->nextEventTime = next_time;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ((Inst*)c)->mode = MODE_CONTINUOUS; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean* enter, fmi2Boolean* term) {
    (void)noSet;
    *term = fmi2False;
    *enter = ball_step_completed((Inst*)c) ? fmi2True : fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Inst*)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (n != 2) return fmi2Error;
    ball_set_states((Inst*)c, x); return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Inst* i = (Inst*)c; if (n != 2) return fmi2Error;
    ball_derivatives(i); dx[0] = i->r[VR_DER_H]; dx[1] = i->r[VR_DER_V]; return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    if (n != 1) return fmi2Error;
    z[0] = ((Inst*)c)->r[VR_H]; return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 2) return fmi2Error;
    ball_get_states((Inst*)c, x); return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c; for (size_t k = 0; k < n; k++) x[k] = 1.0; return fmi2OK;
}
