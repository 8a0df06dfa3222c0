/* FMI 2.0 co-simulation wrapper around jointsim's generated step functions.
 *
 * model.c (CasADi-generated) provides js_step(X, P, W) -> X+ (one hyperperiod of the diagram's
 * master algorithm) and js_out(X, P, W) -> Y (the exported signals at the current time).
 * model_info.h (generated) gives the sizes, start values and the hyperperiod H_HYPER; cs_core.h
 * holds the state, the value-reference layout and the stepping that this file and fmi3_export.c share.
 * The FMU state is the state vector X (plus inputs and parameters), so get/set/serialise state is a copy
 * (fmi2_common.h, shared with the model-exchange wrapper). Only libc and libm are needed. */
#include "fmi2Functions.h"
#include "cs_core.h"

typedef struct {
    Core k;
    fmi2CallbackFunctions cb;
    char name[128];
} Inst;

#define FMI2_KIND fmi2CoSimulation
#define INST_STATE(in) (&(in)->k.s)
#define INST_WORK(in) (&(in)->k.wk)
static int inst_init(Inst* in) { return core_init(&in->k); }
#define INST_ENTER_INIT(in) core_enter_init(&(in)->k)
#define INST_TERMINATE(in) core_terminate(&(in)->k)
static fmi2Status fail(Inst* in, const char* msg);
#include "fmi2_common.h"

static fmi2Status fail(Inst* in, const char* msg) {
    if (in->cb.logger) in->cb.logger(in->cb.componentEnvironment, in->name, fmi2Error, "error", "%s", msg);
    return fmi2Error;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean stopDef, fmi2Real tStop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)tStop;
    Inst* in = (Inst*)c;
    const char* err = core_allowed(&in->k, "SetupExperiment", IN_PHASE(PH_INSTANTIATED));
    if (err) return fail(in, err);
    core_set_time(&in->k, t0);
    return fmi2OK;
}
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    const char* err = core_exit_init(&((Inst*)c)->k);
    return err ? fail((Inst*)c, err) : fmi2OK;
}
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
    (void)noSet;
    const char* err = core_do_step(&((Inst*)c)->k, t, h);
    return err ? fail((Inst*)c, err) : fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status* v) { (void)c; (void)k; *v = fmi2OK; return fmi2OK; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real* v) {
    if (k != fmi2LastSuccessfulTime) return fmi2Discard;
    *v = core_time(&((Inst*)c)->k); return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean* v) { (void)c; (void)k; *v = fmi2False; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String* v) { (void)c; (void)k; (void)v; return fmi2Discard; }
