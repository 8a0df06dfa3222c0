/* FMI 3.0 co-simulation wrapper around jointsim's generated step functions.
 *
 * model.c (CasADi-generated) provides js_step(X, P, W) -> X+ (one hyperperiod of the diagram's
 * master algorithm) and js_out(X, P, W) -> Y (the exported signals at the current time).
 * model_info.h (generated) gives the sizes, start values and the hyperperiod H_HYPER; cs_core.h
 * holds the state, the value-reference layout and the stepping that this file and fmi2_export.c share.
 * FMI 3 adds the independent variable time at TIME_VR, after the parameters.
 * The FMU state is the state vector X (plus inputs and parameters), so get/set/serialise state is a copy.
 * Only libc and libm are needed. */
#include "fmi3Functions.h"
#include "cs_core.h"

#define TIME_VR (NY + NW + NP)

typedef struct {
    Core k;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char name[128];
} Inst;

static fmi3Status fail(Inst* in, const char* msg) {
    if (in->logger) in->logger(in->env, fmi3Error, "error", msg);
    return fmi3Error;
}

const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
        fmi3Boolean vis, fmi3Boolean log, fmi3Boolean eventMode, fmi3Boolean earlyReturn,
        const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
        fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback upd) {
    (void)res; (void)vis; (void)log; (void)eventMode; (void)earlyReturn; (void)req; (void)nreq; (void)upd;
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) return NULL;
    Inst* in = (Inst*)calloc(1, sizeof(Inst));
    if (!in) return NULL;
    in->env = env;
    in->logger = logMessage;
    strncpy(in->name, name ? name : "", sizeof(in->name) - 1);
    if (!core_init(&in->k)) { free(in); return NULL; }
    return in;
}

void fmi3FreeInstance(fmi3Instance c) {
    Inst* in = (Inst*)c;
    if (!in) return;
    work_free(&in->k.wk); free(in);
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
        fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    Inst* in = (Inst*)c;
    const char* err = core_enter_init(&in->k);
    if (err) return fail(in, err);
    core_set_time(&in->k, t0);
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    const char* err = core_exit_init(&((Inst*)c)->k);
    return err ? fail((Inst*)c, err) : fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) {
    const char* err = core_terminate(&((Inst*)c)->k);
    return err ? fail((Inst*)c, err) : fmi3OK;
}
fmi3Status fmi3Reset(fmi3Instance c) { core_reset(&((Inst*)c)->k); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst* in = (Inst*)c; (void)nv;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] == TIME_VR) { v[i] = core_time(&in->k); continue; }
        const char* err = core_get(&in->k, vr[i], &v[i]);
        if (err) return fail(in, err);
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst* in = (Inst*)c; (void)nv;
    for (size_t i = 0; i < n; i++) {
        const char* err = core_set(&in->k, vr[i], v[i]);
        if (err) return fail(in, err);
    }
    return fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
        fmi3Boolean* eventNeeded, fmi3Boolean* terminate, fmi3Boolean* early, fmi3Float64* last) {
    (void)noSet;
    Inst* in = (Inst*)c;
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (early) *early = fmi3False;
    const char* err = core_do_step(&in->k, t, h);
    if (err) return fail(in, err);
    if (last) *last = core_time(&in->k);
    return fmi3OK;
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState* st) {
    return state_copy_out(st, &((Inst*)c)->k.s, sizeof(State)) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState st) { memcpy(&((Inst*)c)->k.s, st, sizeof(State)); return fmi3OK; }
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState* st) { (void)c; free(*st); *st = NULL; return fmi3OK; }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState st, size_t* n) {
    (void)c; (void)st; *n = sizeof(State); return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState st, fmi3Byte b[], size_t n) {
    (void)c; return state_serialize(b, n, st, sizeof(State)) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte b[], size_t n, fmi3FMUState* st) {
    (void)c; return state_deserialize(st, b, n, sizeof(State)) ? fmi3OK : fmi3Error;
}
