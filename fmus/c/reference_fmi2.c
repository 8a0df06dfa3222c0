/* A minimal FMI 2.0 co-simulation wrapper around models.h. */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "reference_models.h"

typedef struct {
    ModelState s;
    fmi2CallbackFunctions cb;
    char name[128];
} Inst;

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)res; (void)vis; (void)log;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Inst* inst = (Inst*)calloc(1, sizeof(Inst));
    if (!inst) return NULL;
    if (cb) inst->cb = *cb;
    strncpy(inst->name, name ? name : "", sizeof(inst->name) - 1);
    model_init(&inst->s);
    return inst;
}
void fmi2FreeInstance(fmi2Component c) { free(c); }
fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop;
    ((Inst*)c)->s.time = t0; return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Inst* i = (Inst*)c; model_start(&i->s); model_outputs(&i->s); return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { model_init(&((Inst*)c)->s); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Inst* i = (Inst*)c;
    model_outputs(&i->s);
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; v[k] = i->s.r[VR_OFFSET[vr[k]]]; }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Inst* i = (Inst*)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; i->s.r[VR_OFFSET[vr[k]]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)noSet;
    int rc = model_do_step(&((Inst*)c)->s, t, h);
    return rc == 0 ? fmi2OK : (rc == 1 ? fmi2Error : (rc == 3 || rc == 4 ? fmi2Discard : fmi2Fatal));
}

/* FMU state: the whole ModelState (canGetAndSetFMUstate, canSerializeFMUstate). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* st) {
    if (*st == NULL) *st = malloc(sizeof(ModelState));
    memcpy(*st, &((Inst*)c)->s, sizeof(ModelState)); return fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    memcpy(&((Inst*)c)->s, st, sizeof(ModelState)); return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* st) { (void)c; free(*st); *st = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t* n) {
    (void)c; (void)st; *n = sizeof(ModelState); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; if (n < sizeof(ModelState)) return fmi2Error; memcpy(b, st, sizeof(ModelState)); return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* st) {
    (void)c; if (n < sizeof(ModelState)) return fmi2Error;
    if (*st == NULL) *st = malloc(sizeof(ModelState));
    memcpy(*st, b, sizeof(ModelState)); return fmi2OK;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v) { (void)c; (void)k; *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard; *v = ((Inst*)c)->s.time; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) {
    if (k != fmi2Terminated) { *v = fmi2False; return fmi2Discard; }
    *v = ((Inst*)c)->s.terminated ? fmi2True : fmi2False; return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v) { (void)c; (void)k; (void)v; return fmi2Discard; }

/* Integer and Boolean variables live in r[] as doubles too. */
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]) {
    Inst* i = (Inst*)c;
    model_outputs(&i->s);
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; v[k] = (fmi2Integer)i->s.r[VR_OFFSET[vr[k]]]; }
    return fmi2OK;
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]) {
    Inst* i = (Inst*)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; i->s.r[VR_OFFSET[vr[k]]] = v[k]; }
    return fmi2OK;
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]) {
    Inst* i = (Inst*)c;
    model_outputs(&i->s);
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; v[k] = i->s.r[VR_OFFSET[vr[k]]] != 0.0; }
    return fmi2OK;
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]) {
    Inst* i = (Inst*)c;
    for (size_t k = 0; k < n; k++) { if (vr[k] >= NVR) return fmi2Error; i->s.r[VR_OFFSET[vr[k]]] = v[k] ? 1.0 : 0.0; }
    return fmi2OK;
}
