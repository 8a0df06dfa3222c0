/* The co-simulation core shared by fmi2_export.c and fmi3_export.c: the instance state, its reset,
 * the outputs and the hyperperiod stepping of the generated js_step/js_out. The wrappers add only
 * their FMI version's API around it. Errors come back as a message (NULL = fine) for the logger. */
#ifndef CS_CORE_H
#define CS_CORE_H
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

typedef struct {
    State s;
    double Xn[NX > 0 ? NX : 1];
    Work wk;
} Core;

static const double X_START[] = X0_VALUES;
static const double P_START[] = P0_VALUES;
static const double W_START[] = W0_VALUES;

static inline void core_reset(Core* k) {
    memcpy(k->s.X, X_START, sizeof(double) * NX);
    if (NP) memcpy(k->s.P, P_START, sizeof(double) * NP);
    if (NW) memcpy(k->s.W, W_START, sizeof(double) * NW);
    k->s.y_valid = 0;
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
    if (r < NY) { core_outputs(k); *v = k->s.Y[r]; }
    else if (r < NY + NW) *v = k->s.W[r - NY];
    else if (r < NY + NW + NP) *v = k->s.P[r - NY - NW];
    else return "unknown value reference";
    return NULL;
}

static inline const char* core_set(Core* k, unsigned int r, double v) {
    if (r >= NY && r < NY + NW) k->s.W[r - NY] = v;
    else if (r >= NY + NW && r < NY + NW + NP) k->s.P[r - NY - NW] = v;
    else return "value reference is not an input or parameter";
    k->s.y_valid = 0;
    return NULL;
}

/* Advance by h, a whole number of hyperperiods; a diverged state stops the step. */
static inline const char* core_do_step(Core* k, double h) {
    long n = hyperperiods_in(h, H_HYPER);
    if (n < 0) return "communication step must be a whole multiple of the model's hyperperiod";
    k->s.y_valid = 0;
    for (long i = 0; i < n; i++) {
        k->wk.arg[0] = k->s.X; k->wk.arg[1] = k->s.P; k->wk.arg[2] = k->s.W;
        k->wk.res[0] = k->Xn;
        if (js_step(k->wk.arg, k->wk.res, k->wk.iw, k->wk.w, 0)) return "step evaluation failed";
        for (int j = 0; j < NX; j++) {
            if (!isfinite(k->Xn[j])) return "state became non-finite (diverged)";
        }
        memcpy(k->s.X, k->Xn, sizeof(double) * NX);
    }
    return NULL;
}

#endif
