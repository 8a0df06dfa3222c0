/* One communication step of a co-simulation FMU in one call from Python (issue 20): set the real
 * inputs, doStep, get the real outputs. Through ctypes each FMI call costs ~0.8 us of argument
 * marshalling; here Python passes one pointer to a struct it filled once, and the step's time and
 * size. The calls and their order are those of the three-call path (fmus/fmu_block.py
 * FMURuntime.set_inputs / do_step / get_outputs), so results are the same bits.
 *
 * status[0..2] receive the statuses of set, doStep and get (-1: not called). The cycle stops after
 * a set or get that returns Error or worse, and after a doStep that returns anything but OK (or asks
 * to end the simulation, FMI 3); the return value is the index of the call it stopped after, or 3. */
#include <stdbool.h>
#include <stddef.h>

typedef struct {
    void* set;
    void* step;
    void* get;
    void* instance;
    const unsigned int* in_vr;
    size_t n_in;
    const double* in;
    const unsigned int* out_vr;
    size_t n_out;
    double* out;
    int status[3];
    bool event, terminate, early;  /* fmi3DoStep's output flags */
    double last;                   /* fmi3DoStep's lastSuccessfulTime */
} js_cycle;

typedef int (*fmi2_set)(void*, const unsigned int*, size_t, const double*);
typedef int (*fmi2_get)(void*, const unsigned int*, size_t, double*);
typedef int (*fmi2_step)(void*, double, double, int);
typedef int (*fmi3_set)(void*, const unsigned int*, size_t, const double*, size_t);
typedef int (*fmi3_get)(void*, const unsigned int*, size_t, double*, size_t);
typedef int (*fmi3_step)(void*, double, double, bool, bool*, bool*, bool*, double*);

int js_fmi2_cycle(js_cycle* k, double t, double h) {
    k->status[0] = k->status[1] = k->status[2] = -1;
    if (k->n_in) {
        k->status[0] = ((fmi2_set)k->set)(k->instance, k->in_vr, k->n_in, k->in);
        if (k->status[0] > 1) return 0;
    }
    k->status[1] = ((fmi2_step)k->step)(k->instance, t, h, 1);
    if (k->status[1] != 0) return 1;
    if (k->n_out) {
        k->status[2] = ((fmi2_get)k->get)(k->instance, k->out_vr, k->n_out, k->out);
        if (k->status[2] > 1) return 2;
    }
    return 3;
}

int js_fmi3_cycle(js_cycle* k, double t, double h) {
    k->status[0] = k->status[1] = k->status[2] = -1;
    if (k->n_in) {
        k->status[0] = ((fmi3_set)k->set)(k->instance, k->in_vr, k->n_in, k->in, k->n_in);
        if (k->status[0] > 1) return 0;
    }
    k->terminate = false;
    k->status[1] = ((fmi3_step)k->step)(k->instance, t, h, true, &k->event, &k->terminate, &k->early, &k->last);
    if (k->status[1] != 0 || k->terminate) return 1;
    if (k->n_out) {
        k->status[2] = ((fmi3_get)k->get)(k->instance, k->out_vr, k->n_out, k->out, k->n_out);
        if (k->status[2] > 1) return 2;
    }
    return 3;
}
