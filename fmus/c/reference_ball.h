/* The bouncing ball of the reference model-exchange FMUs (reference_fmi2_me.c, reference_fmi3_me.c),
 * with the three kinds of events the FMI standard describes:
 *   state event  h crosses 0 falling: v := -e v (event indicator z = h);
 *   time event   at t_kick: v := v + kick (announced as the next event time);
 *   step event   the first completed integrator step at or after t_step_event asks for event mode,
 *                where step_events counts it.
 * Continuous states h [m], v [m/s]; der(h) = v, der(v) = -g + a_push, with a_push [m/s2] a discrete
 * input (declared only in the discrete-input variant): the standard lets it be set in initialisation
 * and event mode only, and the wrappers refuse it in continuous-time mode. That variant's parameter
 * t_end (> 0) is a time event that ends the simulation (terminateSimulation in the event iteration).
 * Value references are the enum below. */
#ifndef REFERENCE_BALL_H
#define REFERENCE_BALL_H
#include <math.h>
#include <stdlib.h>
#include <string.h>

enum { VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_H0, VR_T_KICK, VR_KICK, VR_T_STEP_EVENT, VR_BOUNCES,
       VR_STEP_EVENTS, VR_A_PUSH, VR_T_END, NVR };
enum { MODE_INIT, MODE_EVENT, MODE_CONTINUOUS };

typedef struct {
    double r[NVR];
    double time;
    int kicked, step_event_pending, step_event_done, mode;
} Ball;

static const double BALL_START[NVR] = {1.0, 0.0, 0.0, -9.81, 9.81, 0.7, 1.0, 0.55, 2.0, 0.35, 0.0, 0.0, 0.0, -1.0};

static void ball_reset(Ball* b) { memset(b, 0, sizeof(*b)); memcpy(b->r, BALL_START, sizeof(BALL_START)); }
static void ball_derivatives(Ball* b) { b->r[VR_DER_H] = b->r[VR_V]; b->r[VR_DER_V] = -b->r[VR_G] + b->r[VR_A_PUSH]; }
static void ball_start(Ball* b) { b->r[VR_H] = b->r[VR_H0]; b->r[VR_V] = 0.0; ball_derivatives(b); }

/* Whether the event iteration at the ball's time ends the simulation (the t_end time event). */
static int ball_terminates(const Ball* b) { return b->r[VR_T_END] > 0 && b->time >= b->r[VR_T_END] - 1e-12; }

/* One pass of the event iteration: returns whether the continuous states changed; the next time event. */
static int ball_event(Ball* b, int* next_defined, double* next_time) {
    int changed = 0;
    if (b->r[VR_H] <= 0.0 && b->r[VR_V] < 0.0) {  /* the state event: bounce */
        b->r[VR_H] = 0.0; b->r[VR_V] = -b->r[VR_E] * b->r[VR_V]; b->r[VR_BOUNCES] += 1.0; changed = 1;
    }
    if (!b->kicked && b->time >= b->r[VR_T_KICK] - 1e-12) {  /* the time event */
        b->r[VR_V] += b->r[VR_KICK]; b->kicked = 1; changed = 1;
    }
    if (b->step_event_pending) { b->r[VR_STEP_EVENTS] += 1.0; b->step_event_pending = 0; }
    *next_defined = !b->kicked || b->r[VR_T_END] > b->time;
    *next_time = !b->kicked && (b->r[VR_T_END] <= 0 || b->r[VR_T_KICK] < b->r[VR_T_END]) ? b->r[VR_T_KICK]
                                                                                      : b->r[VR_T_END];
    ball_derivatives(b);
    return changed;
}

/* After a completed integrator step: whether the FMU asks for event mode (the step event). */
static int ball_step_completed(Ball* b) {
    if (!b->step_event_done && b->time >= b->r[VR_T_STEP_EVENT]) {
        b->step_event_done = 1; b->step_event_pending = 1; return 1;
    }
    return 0;
}

static int ball_get(Ball* b, unsigned int vr, double* v) { if (vr >= NVR) return 0; ball_derivatives(b); *v = b->r[vr]; return 1; }
static int ball_set(Ball* b, unsigned int vr, double v) {
    if (vr >= NVR || (vr == VR_A_PUSH && b->mode == MODE_CONTINUOUS)) return 0;  /* a discrete input */
    b->r[vr] = v; return 1;
}
static void ball_set_states(Ball* b, const double* x) { b->r[VR_H] = x[0]; b->r[VR_V] = x[1]; ball_derivatives(b); }
static void ball_get_states(const Ball* b, double* x) { x[0] = b->r[VR_H]; x[1] = b->r[VR_V]; }

#endif
