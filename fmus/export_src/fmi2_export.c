/* FMI 2.0 co-simulation wrapper around jointsim's generated step functions.
 *
 * model.c (CasADi-generated) provides js_step(X, P, W) -> X+ (one hyperperiod of the diagram's
 * master algorithm) and js_out(X, P, W) -> Y (the exported signals at the current time).
 * model_info.h (generated) gives the sizes, start values, the hyperperiod H_HYPER and the value
 * reference layout: outputs [0, NY), inputs [NY, NY + NW), parameters [NY + NW, NY + NW + NP).
 * The FMU state is the state vector X (plus inputs and parameters), so get/set/serialise state is a copy.
 * Only libc and libm are needed. */
#include "fmi2Functions.h"
#include "model_info.h"
#include "js_runtime.h"

int js_step(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_step_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);
int js_out(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_out_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);

typedef struct {
    double X[NX > 0 ? NX : 1], P[NP > 0 ? NP : 1], W[NW > 0 ? NW : 1], Y[NY > 0 ? NY : 1];
    int y_valid;
} State;

typedef struct {
    State s;
    double Xn[NX > 0 ? NX : 1];
    Work wk;
    fmi2CallbackFunctions cb;
    char name[128];
} Inst;

static const double X_START[] = X0_VALUES;
static const double P_START[] = P0_VALUES;
static const double W_START[] = W0_VALUES;

static void log_error(Inst* in, const char* msg) {
    if (in->cb.logger) in->cb.logger(in->cb.componentEnvironment, in->name, fmi2Error, "error", "%s", msg);
}

static void reset(Inst* in) {
    memcpy(in->s.X, X_START, sizeof(double) * NX);
    if (NP) memcpy(in->s.P, P_START, sizeof(double) * NP);
    if (NW) memcpy(in->s.W, W_START, sizeof(double) * NW);
    in->s.y_valid = 0;
}

static void outputs(Inst* in) {
    if (in->s.y_valid) return;
    in->wk.arg[0] = in->s.X; in->wk.arg[1] = in->s.P; in->wk.arg[2] = in->s.W;
    in->wk.res[0] = in->s.Y;
    js_out(in->wk.arg, in->wk.res, in->wk.iw, in->wk.w, 0);
    in->s.y_valid = 1;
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
    if (!work_alloc(&in->wk, js_step_work, js_out_work, 3)) { free(in); return NULL; }
    reset(in);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst* in = (Inst*)c;
    if (!in) return;
    work_free(&in->wk); free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop;
    Inst* in = (Inst*)c;
    in->s.X[0] = round(t0 / H_BASE);  /* the step counter carries time */
    in->s.y_valid = 0;
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Inst*)c)->s.y_valid = 0; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { reset((Inst*)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t k = 0; k < n; k++) {
        fmi2ValueReference r = vr[k];
        if (r < NY) { outputs(in); v[k] = in->s.Y[r]; }
        else if (r < NY + NW) v[k] = in->s.W[r - NY];
        else if (r < NY + NW + NP) v[k] = in->s.P[r - NY - NW];
        else { log_error(in, "unknown value reference"); return fmi2Error; }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t k = 0; k < n; k++) {
        fmi2ValueReference r = vr[k];
        if (r >= NY && r < NY + NW) in->s.W[r - NY] = v[k];
        else if (r >= NY + NW && r < NY + NW + NP) in->s.P[r - NY - NW] = v[k];
        else { log_error(in, "value reference is not an input or parameter"); return fmi2Error; }
    }
    in->s.y_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSet) {
    (void)t; (void)noSet;
    Inst* in = (Inst*)c;
    long n = hyperperiods_in(h, H_HYPER);
    if (n < 0) {
        log_error(in, "communication step must be a whole multiple of the model's hyperperiod");
        return fmi2Error;
    }
    for (long i = 0; i < n; i++) {
        in->wk.arg[0] = in->s.X; in->wk.arg[1] = in->s.P; in->wk.arg[2] = in->s.W;
        in->wk.res[0] = in->Xn;
        if (js_step(in->wk.arg, in->wk.res, in->wk.iw, in->wk.w, 0)) { log_error(in, "step evaluation failed"); return fmi2Error; }
        for (int j = 0; j < NX; j++) {
            if (!isfinite(in->Xn[j])) { log_error(in, "state became non-finite (diverged)"); return fmi2Error; }
        }
        memcpy(in->s.X, in->Xn, sizeof(double) * NX);
    }
    in->s.y_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* st) {
    return state_copy_out(st, &((Inst*)c)->s, sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) { memcpy(&((Inst*)c)->s, st, sizeof(State)); return fmi2OK; }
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
    *v = ((Inst*)c)->s.X[0] * H_BASE; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) { (void)c; (void)k; *v = fmi2False; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
