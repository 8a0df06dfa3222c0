/* The co-simulation core shared by fmi2_export.c and fmi3_export.c: the instance state, its reset,
 * the outputs and the hyperperiod stepping of the generated js_step/js_out, the FMI state machine
 * (a call outside its states is refused and, as every error, leaves the instance in the error state,
 * where only free, reset and getters for debugging remain) and the parameter bounds. The wrappers add
 * only their FMI version's API around it. Errors come back as a message (NULL = fine) for the logger. */
#ifndef CS_CORE_H
#define CS_CORE_H
#include <stdio.h>
#include "model_info.h"
#include "js_runtime.h"

int js_step(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_step_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);
int js_out(const double** arg, double** res, js_int* iw, double* w, int mem);
int js_out_work(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);

/* What an FMU state saves: the state vector X (X[0] counts base steps), parameters, inputs and the
 * cached outputs. */
typedef struct {
    double X[NX > 0 ? NX : 1], P[NP > 0 ? NP : 1], W[NW > 0 ? NW : 1], Y[NY > 0 ? NY : 1];
    int y_valid;
} State;

enum { PH_INSTANTIATED, PH_INIT, PH_STEP, PH_TERMINATED, PH_ERROR };
static const char* const PHASE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated",
                                          "error"};

typedef struct {
    State s;
    double Xn[NX > 0 ? NX : 1];
    Work wk;
    int phase;
    char msg[320];
} Core;

static const double X_START[] = X0_VALUES;
static const double P_START[] = P0_VALUES;
static const double W_START[] = W0_VALUES;
static const double P_MIN[] = P_MIN_VALUES;  /* the blocks' parameter bounds (Parameter lower/upper) */
static const double P_MAX[] = P_MAX_VALUES;
static const int P_POSITIVE[] = P_POSITIVE_VALUES;  /* Parameter(positive=True): strictly above 0 */
static const char* const P_NAMES[] = P_NAME_VALUES;
static const int X_FROM_P[][2] = X_FROM_P_VALUES;  /* (state, parameter) pairs: states that start from one */

static inline void core_reset(Core* k) {
    memcpy(k->s.X, X_START, sizeof(double) * NX);
    if (NP) memcpy(k->s.P, P_START, sizeof(double) * NP);
    if (NW) memcpy(k->s.W, W_START, sizeof(double) * NW);
    k->s.y_valid = 0;
    k->phase = PH_INSTANTIATED;
}

/* An error: its message, and the instance is in the error state from now on. */
static inline const char* core_fail(Core* k, const char* msg) {
    k->phase = PH_ERROR;
    if (msg != k->msg) snprintf(k->msg, sizeof(k->msg), "%s", msg);
    return k->msg;
}

/* NULL when ``call`` is allowed now (``allowed``: a bit per phase), else the refusal. */
static inline const char* core_allowed(Core* k, const char* call, int allowed) {
    if (allowed & (1 << k->phase)) return NULL;
    snprintf(k->msg, sizeof(k->msg), "%s is not allowed in the %s state", call, PHASE_NAMES[k->phase]);
    return core_fail(k, k->msg);
}
#define IN_PHASE(p) (1 << (p))

static inline const char* core_enter_init(Core* k) {
    const char* err = core_allowed(k, "EnterInitializationMode", IN_PHASE(PH_INSTANTIATED));
    if (!err) k->phase = PH_INIT;
    return err;
}

/* States that start from a parameter take its (possibly set) value: read in initialisation mode
 * (so outputs follow the parameters set there) and for good when it is left. */
static inline void core_start_states(Core* k) {
    for (int i = 0; i < N_X_FROM_P; i++) k->s.X[X_FROM_P[i][0]] = k->s.P[X_FROM_P[i][1]];
}

static inline const char* core_exit_init(Core* k) {
    const char* err = core_allowed(k, "ExitInitializationMode", IN_PHASE(PH_INIT));
    if (err) return err;
    core_start_states(k);
    k->s.y_valid = 0;
    k->phase = PH_STEP;
    return NULL;
}

static inline const char* core_terminate(Core* k) {
    const char* err = core_allowed(k, "Terminate", IN_PHASE(PH_STEP));
    if (!err) k->phase = PH_TERMINATED;
    return err;
}

/* Work arrays and start values; 0 when memory runs out. */
static inline int core_init(Core* k) {
    if (!work_alloc(&k->wk, js_step_work, js_out_work, 3)) return 0;
    core_reset(k);
    return 1;
}

static inline void core_set_time(Core* k, double t0) {
    k->s.X[0] = round(t0 / H_BASE);  /* the step counter carries time */
    k->s.y_valid = 0;
}

static inline double core_time(const Core* k) { return k->s.X[0] * H_BASE; }

static inline void core_outputs(Core* k) {
    if (k->s.y_valid) return;
    k->wk.arg[0] = k->s.X; k->wk.arg[1] = k->s.P; k->wk.arg[2] = k->s.W;
    k->wk.res[0] = k->s.Y;
    js_out(k->wk.arg, k->wk.res, k->wk.iw, k->wk.w, 0);
    k->s.y_valid = 1;
}

/* Value references: outputs [0, NY), inputs [NY, NY + NW), parameters [NY + NW, NY + NW + NP). */
static inline const char* core_get(Core* k, unsigned int r, double* v) {
    const char* err = core_allowed(k, "GetReal",
                                   IN_PHASE(PH_INIT) | IN_PHASE(PH_STEP) | IN_PHASE(PH_TERMINATED) | IN_PHASE(PH_ERROR));
    if (err) return err;
    if (r < NY) {
        if (k->phase == PH_INIT && !k->s.y_valid) core_start_states(k);  /* as exiting would set them */
        core_outputs(k);
        *v = k->s.Y[r];
    }
    else if (r < NY + NW) *v = k->s.W[r - NY];
    else if (r < NY + NW + NP) *v = k->s.P[r - NY - NW];
    else return core_fail(k, "unknown value reference");
    return NULL;
}

/* Inputs and (tunable) parameters, before and after initialisation; a parameter outside its bounds
 * is refused with its name. */
static inline const char* core_set(Core* k, unsigned int r, double v) {
    const char* err = core_allowed(k, "SetReal", IN_PHASE(PH_INSTANTIATED) | IN_PHASE(PH_INIT) | IN_PHASE(PH_STEP));
    if (err) return err;
    if (r >= NY && r < NY + NW) k->s.W[r - NY] = v;
    else if (r >= NY + NW && r < NY + NW + NP) {
        unsigned int i = r - NY - NW;
        if (!(v >= P_MIN[i] && v <= P_MAX[i]) || (P_POSITIVE[i] && !(v > 0))) {
            snprintf(k->msg, sizeof(k->msg), "parameter %s = %.17g is outside its bounds [%.17g, %.17g]%s",
                     P_NAMES[i], v, P_MIN[i], P_MAX[i], P_POSITIVE[i] ? " (must be > 0)" : "");
            return core_fail(k, k->msg);
        }
        k->s.P[i] = v;
    }
    else return core_fail(k, "value reference is not an input or parameter");
    k->s.y_valid = 0;
    return NULL;
}

/* Advance from t by h, a whole number of hyperperiods; t must be the instance's time; a diverged
 * state stops the step. */
static inline const char* core_do_step(Core* k, double t, double h) {
    const char* err = core_allowed(k, "DoStep", IN_PHASE(PH_STEP));
    if (err) return err;
    if (fabs(t - core_time(k)) > 1e-6 * H_BASE) {
        snprintf(k->msg, sizeof(k->msg), "currentCommunicationPoint %.17g s is not the FMU's time %.17g s",
                 t, core_time(k));
        return core_fail(k, k->msg);
    }
    long n = hyperperiods_in(h, H_HYPER);
    if (n < 0) {
        snprintf(k->msg, sizeof(k->msg), "communication step %.17g s is not a whole multiple of the model's "
                 "hyperperiod %.17g s", h, H_HYPER);
        return core_fail(k, k->msg);
    }
    k->s.y_valid = 0;
    for (long i = 0; i < n; i++) {
        k->wk.arg[0] = k->s.X; k->wk.arg[1] = k->s.P; k->wk.arg[2] = k->s.W;
        k->wk.res[0] = k->Xn;
        if (js_step(k->wk.arg, k->wk.res, k->wk.iw, k->wk.w, 0)) return core_fail(k, "step evaluation failed");
        for (int j = 0; j < NX; j++) {
            if (!isfinite(k->Xn[j])) return core_fail(k, "state became non-finite (diverged)");
        }
        memcpy(k->s.X, k->Xn, sizeof(double) * NX);
    }
    return NULL;
}

#endif
