/* FMI 2.0 co-simulation wrapper around jointsim's generated step functions.
 *
 * model.c (CasADi-generated) provides js_step(X, P, W) -> X+ (one hyperperiod of the diagram's
 * master algorithm) and js_out(X, P, W) -> Y (the exported signals at the current time).
 * model_info.h (generated) gives the sizes, start values and the hyperperiod H_HYPER; cs_core.h
 * holds the state, the value-reference layout and the stepping that this file and fmi3_export.c share.
 * The FMU state is the state vector X (plus inputs and parameters), so get/set/serialise state is a copy.
 * Only libc and libm are needed. */
#include "fmi2Functions.h"
#include "cs_core.h"

typedef struct {
    Core k;
    fmi2CallbackFunctions cb;
    char name[128];
} Inst;

static fmi2Status fail(Inst* in, const char* msg) {
    if (in->cb.logger) in->cb.logger(in->cb.componentEnvironment, in->name, fmi2Error, "error", "%s", msg);
    return fmi2Error;
}

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)res; (void)vis; (void)log;
    if (type != fmi2CoSimulation || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Inst* in = (Inst*)calloc(1, sizeof(Inst));
    if (!in) return NULL;
    if (cb) in->cb = *cb;
    strncpy(in->name, name ? name : "", sizeof(in->name) - 1);
    if (!core_init(&in->k)) { free(in); return NULL; }
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst* in = (Inst*)c;
    if (!in) return;
    work_free(&in->k.wk); free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop;
    core_set_time(&((Inst*)c)->k, t0);
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Inst*)c)->k.s.y_valid = 0; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { core_reset(&((Inst*)c)->k); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t i = 0; i < n; i++) {
        const char* err = core_get(&in->k, vr[i], &v[i]);
        if (err) return fail(in, err);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t i = 0; i < n; i++) {
        const char* err = core_set(&in->k, vr[i], v[i]);
        if (err) return fail(in, err);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)t; (void)noSet;
    const char* err = core_do_step(&((Inst*)c)->k, h);
    return err ? fail((Inst*)c, err) : fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* st) {
    return state_copy_out(st, &((Inst*)c)->k.s, sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { memcpy(&((Inst*)c)->k.s, st, sizeof(State)); return fmi2OK; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* st) { (void)c; free(*st); *st = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t* n) {
    (void)c; (void)st; *n = sizeof(State); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; return state_serialize(b, n, st, sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* st) {
    (void)c; return state_deserialize(st, b, n, sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v) { (void)c; (void)k; *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = core_time(&((Inst*)c)->k); return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) { (void)c; (void)k; *v = fmi2False; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
