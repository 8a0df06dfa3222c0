/* Models of the reference co-simulation FMUs (built by fmus/reference_fmus.py at test time).
 * model_vars.h (generated) defines NV, the V_<name> value references and DEFAULTS.
 * Fault injection (for the master's error handling tests): fail_at_step / fatal_at_step make
 * doStep return Error / Fatal at that step index, nan_after makes the outputs NaN from that time,
 * terminate_at makes the FMU end the simulation itself: a step beyond that time is refused with
 * fmi2Discard + fmi2Terminated (FMI 2) or terminateSimulation (FMI 3); end_after completes the step
 * that reaches that time and then asks to end, as the Modelica Reference FMU Stair does (FMI 2:
 * fmi2Discard, fmi2Terminated, fmi2LastSuccessfulTime = the step's end; FMI 3: OK with
 * terminateSimulation and lastSuccessfulTime = the step's end); crash_at_step calls abort()
 * and hang_at_step never returns from doStep at that step index (the isolation tests). */
#include <stdlib.h>
#include <string.h>
#include <math.h>
#include "model_vars.h"

/* 64-bit integer variables (FMI 3 Int64 / UInt64) keep their exact bits in their double slot */
static unsigned long long slot_bits(const double* slot) { unsigned long long b; memcpy(&b, slot, 8); return b; }
static void put_bits(double* slot, unsigned long long b) { memcpy(slot, &b, 8); }

typedef struct {
    double r[NV];
    double time;
    double steps;
    int terminated;
} ModelState;

static void model_init(ModelState* s) {
    const double d[NV] = DEFAULTS;
    for (int i = 0; i < NV; i++) s->r[i] = d[i];
#ifdef BIT_STARTS
    BIT_STARTS  /* the start values of the 64-bit integer variables, exactly */
#endif
    s->time = 0.0;
    s->steps = 0.0;
    s->terminated = 0;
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
#elif defined(MODEL_PI_LIMITED)
/* PI speed controller with output limits (like Modelica's LimPID): y = lim(kp e + ki xi), e = w_ref - w,
 * limits +-y_max, integration held while limited (anti-windup). The limiter's relation (below, inside,
 * above) is an event quantity: it changes only inside doStep (at its end) and at initialisation, as in
 * tools whose relations change at events only. Between steps the output follows the inputs with the
 * relation of the last event: a master that sets inputs and reads the output before doStep sees the
 * unlimited value. */
static double pi_raw(const ModelState* s) {
    return s->r[V_kp] * (s->r[V_w_ref] - s->r[V_w]) + s->r[V_ki] * s->r[V_xi];
}
static void pi_relation(ModelState* s) {
    double u = pi_raw(s);
    s->r[V_limited] = u > s->r[V_y_max] ? 1.0 : (u < -s->r[V_y_max] ? -1.0 : 0.0);
}
static void model_start(ModelState* s) { s->r[V_xi] = 0.0; pi_relation(s); }
static void model_step(ModelState* s, double h) {
    if (s->r[V_limited] == 0.0) s->r[V_xi] += h * (s->r[V_w_ref] - s->r[V_w]);
    pi_relation(s);
}
static void model_outputs(ModelState* s) {
    double m = s->r[V_limited];
    s->r[V_y] = m > 0 ? s->r[V_y_max] : (m < 0 ? -s->r[V_y_max] : pi_raw(s));
    if (s->r[V_nan_after] >= 0 && s->time >= s->r[V_nan_after]) s->r[V_y] = NAN;
}
#elif defined(MODEL_DRIVETRAIN)
/* Drivetrain: motor inertia J1 driven by tau, shaft (k, d) to a load inertia J2 with viscous loss b2;
 * output the load speed w2 (no feedthrough). RK4 with 50 substeps per communication step. */
static void model_start(ModelState* s) {
    s->r[V_phi1] = 0.0; s->r[V_w1] = 0.0; s->r[V_phi2] = 0.0; s->r[V_w2] = 0.0;
}
static void dt_rhs(const double* r, const double* x, double* dx) {
    double shaft = r[V_k] * (x[0] - x[2]) + r[V_d] * (x[1] - x[3]);
    dx[0] = x[1]; dx[1] = (r[V_tau] - shaft) / r[V_J1];
    dx[2] = x[3]; dx[3] = (shaft - r[V_b2] * x[3]) / r[V_J2];
}
static void model_step(ModelState* s, double h) {
    const int n = 50;
    double dt = h / n, x[4] = {s->r[V_phi1], s->r[V_w1], s->r[V_phi2], s->r[V_w2]};
    for (int i = 0; i < n; i++) {
        double k1[4], k2[4], k3[4], k4[4], y[4];
        dt_rhs(s->r, x, k1);
        for (int j = 0; j < 4; j++) y[j] = x[j] + dt / 2 * k1[j];
        dt_rhs(s->r, y, k2);
        for (int j = 0; j < 4; j++) y[j] = x[j] + dt / 2 * k2[j];
        dt_rhs(s->r, y, k3);
        for (int j = 0; j < 4; j++) y[j] = x[j] + dt * k3[j];
        dt_rhs(s->r, y, k4);
        for (int j = 0; j < 4; j++) x[j] += dt / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    s->r[V_phi1] = x[0]; s->r[V_w1] = x[1]; s->r[V_phi2] = x[2]; s->r[V_w2] = x[3];
}
static void model_outputs(ModelState* s) {
    if (s->r[V_nan_after] >= 0 && s->time >= s->r[V_nan_after]) s->r[V_w2] = NAN;
}
#elif defined(MODEL_COUNTER)
/* Integer and boolean ports: while enable, count += increment each step, saturating at limit. */
static void model_start(ModelState* s) { s->r[V_count] = 0.0; s->r[V_saturated] = 0.0; }
static void model_step(ModelState* s, double h) {
    (void)h;
    if (s->r[V_enable] != 0.0 && s->r[V_count] < s->r[V_limit]) {
        double c = s->r[V_count] + s->r[V_increment];
        s->r[V_count] = c > s->r[V_limit] ? s->r[V_limit] : c;
    }
    s->r[V_saturated] = s->r[V_count] >= s->r[V_limit] ? 1.0 : 0.0;
}
static void model_outputs(ModelState* s) { (void)s; }
#elif defined(MODEL_STATESPACE)
/* FMI 3 arrays: dx/dt = A x + B u, y = C x (2 x 2 matrices, row major), RK4 with 50 substeps. */
static void ss_rhs(const double* r, const double* x, double* dx) {
    for (int i = 0; i < 2; i++) {
        dx[i] = 0.0;
        for (int j = 0; j < 2; j++) dx[i] += r[V_A + 2 * i + j] * x[j] + r[V_B + 2 * i + j] * r[V_u + j];
    }
}
static void model_start(ModelState* s) { s->r[V_x] = s->r[V_x0]; s->r[V_x + 1] = s->r[V_x0 + 1]; }
static void model_step(ModelState* s, double h) {
    const int n = 50;
    double dt = h / n, *x = &s->r[V_x];
    for (int k = 0; k < n; k++) {
        double k1[2], k2[2], k3[2], k4[2], y[2];
        ss_rhs(s->r, x, k1);
        for (int j = 0; j < 2; j++) y[j] = x[j] + dt / 2 * k1[j];
        ss_rhs(s->r, y, k2);
        for (int j = 0; j < 2; j++) y[j] = x[j] + dt / 2 * k2[j];
        ss_rhs(s->r, y, k3);
        for (int j = 0; j < 2; j++) y[j] = x[j] + dt * k3[j];
        ss_rhs(s->r, y, k4);
        for (int j = 0; j < 2; j++) x[j] += dt / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
}
static void model_outputs(ModelState* s) {
    for (int i = 0; i < 2; i++) s->r[V_y + i] = s->r[V_C + 2 * i] * s->r[V_x] + s->r[V_C + 2 * i + 1] * s->r[V_x + 1];
}
#elif defined(MODEL_CLOCK64)
/* A nanosecond count beyond 2^53 (FMI 3 UInt64, exact): ns = ns0 at the start, + 1 per step. */
static void model_start(ModelState* s) { put_bits(&s->r[V_ns], slot_bits(&s->r[V_ns0])); }
static void model_step(ModelState* s, double h) { (void)h; put_bits(&s->r[V_ns], slot_bits(&s->r[V_ns]) + 1ULL); }
static void model_outputs(ModelState* s) { (void)s; }
#elif defined(MODEL_RELAY64)
/* y = u + 1 in exact 64-bit unsigned arithmetic (direct feedthrough). */
static void model_start(ModelState* s) { (void)s; }
static void model_step(ModelState* s, double h) { (void)s; (void)h; }
static void model_outputs(ModelState* s) { put_bits(&s->r[V_y], slot_bits(&s->r[V_u]) + 1ULL); }
#else
#error "define MODEL_ROTOR, MODEL_PD, MODEL_PI_LIMITED, MODEL_DRIVETRAIN, MODEL_COUNTER, MODEL_STATESPACE, MODEL_CLOCK64 or MODEL_RELAY64"
#endif

/* 0 ok, 1 error, 2 fatal, 3 the FMU ends the simulation (the step is not taken), 4 the step is taken
 * and then the FMU ends the simulation */
static int model_do_step(ModelState* s, double t, double h) {
    if (s->terminated || (s->r[V_terminate_at] >= 0 && t + h > s->r[V_terminate_at] * (1 + 1e-12))) {
        s->terminated = 1;
        return 3;
    }
    if (s->r[V_crash_at_step] >= 0 && s->steps == s->r[V_crash_at_step]) abort();
    if (s->r[V_hang_at_step] >= 0 && s->steps == s->r[V_hang_at_step]) {
        for (volatile int spin = 1; spin;) { }
    }
    if (s->r[V_fatal_at_step] >= 0 && s->steps == s->r[V_fatal_at_step]) return 2;
    if (s->r[V_fail_at_step] >= 0 && s->steps == s->r[V_fail_at_step]) return 1;
    model_step(s, h);
    s->time = t + h;
    s->steps += 1;
    model_outputs(s);
    if (s->r[V_end_after] >= 0 && s->time >= s->r[V_end_after] * (1 - 1e-12)) {
        s->terminated = 1;
        return 4;
    }
    return 0;
}
