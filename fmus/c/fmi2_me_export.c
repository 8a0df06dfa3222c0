/* FMI 2.0 model-exchange wrapper around jointsim's generated functions for purely continuous
 * diagrams: js_der(t, x, P, W) -> dx and js_out(t, x, P, W) -> Y. The importer integrates.
 * Value references: outputs [0, NY), inputs [NY, NY+NW), parameters [NY+NW, NY+NW+NP),
 * states [S0, S0+NX), derivatives [S0+NX, S0+2NX) with S0 = NY+NW+NP. No events. */
#include "fmi2Functions.h"
#include "model_info.h"
#include "js_runtime.h"

int js_der(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_der_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);
int js_out(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_out_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);

#define S0 (NY + NW + NP)

typedef struct {
    double t, x[NX > 0 ? NX : 1], dx[NX > 0 ? NX : 1], P[NP > 0 ? NP : 1], W[NW > 0 ? NW : 1], Y[NY > 0 ? NY : 1];
    int valid;
} State;

typedef struct {
    State s;
    Work wk;
    fmi2CallbackFunctions cb;
    char name[128];
} Inst;

static const double X_START[] = X0_VALUES;
static const double P_START[] = P0_VALUES;
static const double W_START[] = W0_VALUES;

static void reset(Inst* in) {
    in->s.t = 0.0;
    memcpy(in->s.x, X_START, sizeof(double) * NX);
    if (NP) memcpy(in->s.P, P_START, sizeof(double) * NP);
    if (NW) memcpy(in->s.W, W_START, sizeof(double) * NW);
    in->s.valid = 0;
}

static void evaluate(Inst* in) {
    if (in->s.valid) return;
    in->wk.arg[0] = &in->s.t; in->wk.arg[1] = in->s.x; in->wk.arg[2] = in->s.P; in->wk.arg[3] = in->s.W;
    in->wk.res[0] = in->s.dx;
    js_der(in->wk.arg, in->wk.res, in->wk.iw, in->wk.w, 0);
    in->wk.res[0] = in->s.Y;
    js_out(in->wk.arg, in->wk.res, in->wk.iw, in->wk.w, 0);
    in->s.valid = 1;
}

#define FMI2_KIND fmi2ModelExchange
#define INST_STATE(in) (&(in)->s)
#define INST_WORK(in) (&(in)->wk)
static int inst_init(Inst* in) {
    if (!work_alloc(&in->wk, js_der_work, js_out_work, 4)) return 0;
    reset(in);
    return 1;
}
#include "fmi2_common.h"

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop;
    ((Inst*)c)->s.t = t0; ((Inst*)c)->s.valid = 0; return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { ((Inst*)c)->s.valid = 0; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { reset((Inst*)c); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t k = 0; k < n; k++) {
        fmi2ValueReference r = vr[k];
        if (r < NY) { evaluate(in); v[k] = in->s.Y[r]; }
        else if (r < NY + NW) v[k] = in->s.W[r - NY];
        else if (r < S0) v[k] = in->s.P[r - NY - NW];
        else if (r < S0 + NX) v[k] = in->s.x[r - S0];
        else if (r < S0 + 2 * NX) { evaluate(in); v[k] = in->s.dx[r - S0 - NX]; }
        else return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    Inst* in = (Inst*)c;
    for (size_t k = 0; k < n; k++) {
        fmi2ValueReference r = vr[k];
        if (r >= NY && r < NY + NW) in->s.W[r - NY] = v[k];
        else if (r >= NY + NW && r < S0) in->s.P[r - NY - NW] = v[k];
        else if (r >= S0 && r < S0 + NX) in->s.x[r - S0] = v[k];
        else return fmi2Error;
    }
    in->s.valid = 0;
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* info) {
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False; info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False; info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False; info->nextEventTime = 0.0;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet, fmi2Boolean* enter, fmi2Boolean* term) {
    (void)c; (void)noSet; *enter = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Inst*)c)->s.t = t; ((Inst*)c)->s.valid = 0; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    Inst* in = (Inst*)c;
    if (nx != NX) return fmi2Error;
    memcpy(in->s.x, x, sizeof(double) * NX); in->s.valid = 0; return fmi2OK;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    Inst* in = (Inst*)c;
    if (nx != NX) return fmi2Error;
    evaluate(in);
    for (int i = 0; i < NX; i++) if (!isfinite(in->s.dx[i])) return fmi2Error;
    memcpy(dx, in->s.dx, sizeof(double) * NX); return fmi2OK;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) { (void)c; (void)z; return nz == 0 ? fmi2OK : fmi2Error; }
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    Inst* in = (Inst*)c;
    if (nx != NX) return fmi2Error;
    memcpy(x, in->s.x, sizeof(double) * NX); return fmi2OK;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)c; for (size_t i = 0; i < nx; i++) x[i] = 1.0; return fmi2OK;
}
