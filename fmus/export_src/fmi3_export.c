/* FMI 3.0 co-simulation wrapper around jointsim's generated step functions.
 *
 * model.c (CasADi-generated) provides js_step(X, P, W) -> X+ (one hyperperiod of the diagram's
 * master algorithm) and js_out(X, P, W) -> Y (the exported signals at the current time).
 * model_info.h (generated) gives the sizes, start values, the hyperperiod H_HYPER and the value
 * reference layout: outputs [0, NY), inputs [NY, NY + NW), parameters [NY + NW, NY + NW + NP).
 * The FMU state is the state vector X (plus inputs and parameters), so get/set/serialise state is a copy.
 * Only libc and libm are needed. */
#include "fmi3Functions.h"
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
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    char name[128];
} Inst;

static const double X_START[] = X0_VALUES;
static const double P_START[] = P0_VALUES;
static const double W_START[] = W0_VALUES;

static void log_error(Inst* in, const char* msg) {
    if (in->logger) in->logger(in->env, fmi3Error, "error", msg);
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


#define TIME_VR (NY + NW + NP)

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
    if (!work_alloc(&in->wk, js_step_work, js_out_work, 3)) { free(in); return NULL; }
    reset(in);
    return in;
}

void fmi3FreeInstance(fmi3Instance c) {
    Inst* in = (Inst*)c;
    if (!in) return;
    work_free(&in->wk); free(in);
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
        fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop;
    Inst* in = (Inst*)c;
    in->s.X[0] = round(t0 / H_BASE);
    in->s.y_valid = 0;
    return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { ((Inst*)c)->s.y_valid = 0; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { reset((Inst*)c); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst* in = (Inst*)c; (void)nv;
    for (size_t k = 0; k < n; k++) {
        fmi3ValueReference r = vr[k];
        if (r < NY) { outputs(in); v[k] = in->s.Y[r]; }
        else if (r < NY + NW) v[k] = in->s.W[r - NY];
        else if (r < NY + NW + NP) v[k] = in->s.P[r - NY - NW];
        else if (r == TIME_VR) v[k] = in->s.X[0] * H_BASE;
        else { log_error(in, "unknown value reference"); return fmi3Error; }
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst* in = (Inst*)c; (void)nv;
    for (size_t k = 0; k < n; k++) {
        fmi3ValueReference r = vr[k];
        if (r >= NY && r < NY + NW) in->s.W[r - NY] = v[k];
        else if (r >= NY + NW && r < NY + NW + NP) in->s.P[r - NY - NW] = v[k];
        else { log_error(in, "value reference is not an input or parameter"); return fmi3Error; }
    }
    in->s.y_valid = 0;
    return fmi3OK;
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
        fmi3Boolean* eventNeeded, fmi3Boolean* terminate, fmi3Boolean* early, fmi3Float64* last) {
    (void)t; (void)noSet;
    Inst* in = (Inst*)c;
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = fmi3False;
    if (early) *early = fmi3False;
    long n = hyperperiods_in(h, H_HYPER);
    if (n < 0) {
        log_error(in, "communication step must be a whole multiple of the model's hyperperiod");
        return fmi3Error;
    }
    for (long i = 0; i < n; i++) {
        in->wk.arg[0] = in->s.X; in->wk.arg[1] = in->s.P; in->wk.arg[2] = in->s.W;
        in->wk.res[0] = in->Xn;
        if (js_step(in->wk.arg, in->wk.res, in->wk.iw, in->wk.w, 0)) { log_error(in, "step evaluation failed"); return fmi3Error; }
        for (int j = 0; j < NX; j++) {
            if (!isfinite(in->Xn[j])) { log_error(in, "state became non-finite (diverged)"); return fmi3Error; }
        }
        memcpy(in->s.X, in->Xn, sizeof(double) * NX);
    }
    in->s.y_valid = 0;
    if (last) *last = in->s.X[0] * H_BASE;
    return fmi3OK;
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState* st) {
    return state_copy_out(st, &((Inst*)c)->s, sizeof(State)) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState st) { memcpy(&((Inst*)c)->s, st, sizeof(State)); return fmi3OK; }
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
