/* Models of the reference co-simulation FMUs (built by fmus/reference_fmus.py at test time).
 * model_vars.h (generated) defines NV, the V_<name> value references and DEFAULTS.
 * Fault injection (for the master's error handling tests): fail_at_step / fatal_at_step make
 * doStep return Error / Fatal at that step index, nan_after makes the outputs NaN from that time. */
#include <math.h>
#include "model_vars.h"

typedef struct {
    double r[NV];
    double time;
    double steps;
} ModelState;

static void model_init(ModelState* s) {
    const double d[NV] = DEFAULTS;
    for (int i = 0; i < NV; i++) s->r[i] = d[i];
    s->time = 0.0;
    s->steps = 0.0;
}

#if defined(MODEL_ROTOR)
/* Rotor plant: J ddphi + c dphi + k phi = tau, integrated by RK4 with 50 substeps. */
static void model_start(ModelState* s) { s->r[V_phi] = s->r[V_phi0]; s->r[V_w] = 0.0; }
static void rotor_rhs(const double* r, double phi, double w, double* dphi, double* dw) {
    *dphi = w;
    *dw = (r[V_tau] - r[V_c] * w - r[V_k] * phi) / r[V_J];
}
static void model_step(ModelState* s, double h) {
    const int n = 50;
    double dt = h / n, phi = s->r[V_phi], w = s->r[V_w];
    for (int i = 0; i < n; i++) {
        double a1, b1, a2, b2, a3, b3, a4, b4;
        rotor_rhs(s->r, phi, w, &a1, &b1);
        rotor_rhs(s->r, phi + dt / 2 * a1, w + dt / 2 * b1, &a2, &b2);
        rotor_rhs(s->r, phi + dt / 2 * a2, w + dt / 2 * b2, &a3, &b3);
        rotor_rhs(s->r, phi + dt * a3, w + dt * b3, &a4, &b4);
        phi += dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4);
        w += dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4);
    }
    s->r[V_phi] = phi;
    s->r[V_w] = w;
}
static void model_outputs(ModelState* s) {
    if (s->r[V_nan_after] >= 0 && s->time >= s->r[V_nan_after]) { s->r[V_phi] = NAN; s->r[V_w] = NAN; }
}
#elif defined(MODEL_PD)
/* PD controller with direct feedthrough: tau = kp (ref - phi) - kd w. */
static void model_start(ModelState* s) { (void)s; }
static void model_step(ModelState* s, double h) { (void)s; (void)h; }
static void model_outputs(ModelState* s) {
    s->r[V_tau] = s->r[V_kp] * (s->r[V_ref] - s->r[V_phi]) - s->r[V_kd] * s->r[V_w];
    if (s->r[V_nan_after] >= 0 && s->time >= s->r[V_nan_after]) s->r[V_tau] = NAN;
}
#else
#error "define MODEL_ROTOR or MODEL_PD"
#endif

/* 0 ok, 1 error, 2 fatal */
static int model_do_step(ModelState* s, double t, double h) {
    if (s->r[V_fatal_at_step] >= 0 && s->steps == s->r[V_fatal_at_step]) return 2;
    if (s->r[V_fail_at_step] >= 0 && s->steps == s->r[V_fail_at_step]) return 1;
    model_step(s, h);
    s->time = t + h;
    s->steps += 1;
    model_outputs(s);
    return 0;
}
