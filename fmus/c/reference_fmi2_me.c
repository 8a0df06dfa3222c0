/* A minimal FMI 2.0 model-exchange FMU: a bouncing ball with the three kinds of events the
 * standard describes (built by fmus/reference_fmus.py for the importer's tests):
 *   state event  h crosses 0 falling: v := -e v (event indicator z = h, fmi2GetEventIndicators);
 *   time event   at t_kick: v := v + kick (announced by fmi2NewDiscreteStates as nextEventTime);
 *   step event   the first completed integrator step at or after t_step_event asks for event mode
 *                (fmi2CompletedIntegratorStep), where step_events counts it.
 * Continuous states h [m], v [m/s]; der(h) = v, der(v) = -g. Compiled with fmpy's FMI headers. */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"

enum { VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_H0, VR_T_KICK, VR_KICK, VR_T_STEP_EVENT, VR_BOUNCES,
       VR_STEP_EVENTS, NVR };

typedef struct {
    double r[NVR];
    double time;
    int kicked, step_event_pending, step_event_done;
} Inst;

static const double START[NVR] = {1.0, 0.0, 0.0, -9.81, 9.81, 0.7, 1.0, 0.55, 2.0, 0.35, 0.0, 0.0};

static void derivatives(Inst* i) { i->r[VR_DER_H] = i->r[VR_V]; i->r[VR_DER_V] = -i->r[VR_G]; }

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}
fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)name; (void)res; (void)cb; (void)vis; (void)log;
    if (type != fmi2ModelExchange || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Inst* i = (Inst*)calloc(1, sizeof(Inst));
    if (i) memcpy(i->r, START, sizeof(START));
    return i;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop; ((Inst*)c)->time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Inst* i = (Inst*)c;
    i->r[VR_H] = i->r[VR_H0]; i->r[VR_V] = 0.0; derivatives(i); return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { memcpy(((Inst*)c)->r, START, sizeof(START)); return fmi2OK; }
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Inst* i = (Inst*)c; derivatives(i);
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; v[k] = i->r[vr[k]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Inst* i = (Inst*)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; i->r[vr[k]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* e) {
    Inst* i = (Inst*)c;
    memset(e, 0, sizeof(*e));
    if (i->r[VR_H] <= 0.0 && i->r[VR_V] < 0.0) {  /* the state event: bounce */
        i->r[VR_H] = 0.0; i->r[VR_V] = -i->r[VR_E] * i->r[VR_V]; i->r[VR_BOUNCES] += 1.0;
        e->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (!i->kicked && i->time >= i->r[VR_T_KICK] - 1e-12) {  /* the time event */
        i->r[VR_V] += i->r[VR_KICK]; i->kicked = 1; e->valuesOfContinuousStatesChanged = fmi2True;
    }
    if (i->step_event_pending) { i->r[VR_STEP_EVENTS] += 1.0; i->step_event_pending = 0; }
    if (!i->kicked) { e->nextEventTimeDefined = fmi2True; e->nextEventTime = i->r[VR_T_KICK]; }
    derivatives(i);
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean* enter, fmi2Boolean* term) {
    Inst* i = (Inst*)c; (void)noSet;
    *term = fmi2False;
    *enter = fmi2False;
    if (!i->step_event_done && i->time >= i->r[VR_T_STEP_EVENT]) {
        i->step_event_done = 1; i->step_event_pending = 1; *enter = fmi2True;
    }
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Inst*)c)->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Inst* i = (Inst*)c; if (n != 2) return fmi2Error;
    i->r[VR_H] = x[0]; i->r[VR_V] = x[1]; derivatives(i); return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Inst* i = (Inst*)c; if (n != 2) return fmi2Error;
    derivatives(i); dx[0] = i->r[VR_DER_H]; dx[1] = i->r[VR_DER_V]; return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    if (n != 1) return fmi2Error;
    z[0] = ((Inst*)c)->r[VR_H]; return fmi2OK;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Inst* i = (Inst*)c; if (n != 2) return fmi2Error;
    x[0] = i->r[VR_H]; x[1] = i->r[VR_V]; return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    (void)c; for (size_t k = 0; k < n; k++) x[k] = 1.0; return fmi2OK;
}
