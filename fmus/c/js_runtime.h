/* Shared by jointsim's FMI wrappers (fmi2_export.c, fmi3_export.c, fmi2_me_export.c):
 * CasADi work arrays sized for two generated functions, the FMU state as one flat struct that
 * get/set/serialise copy, and the whole-hyperperiod check of a communication step.
 * Header-only (static inline functions), so an FMU's sources/ rebuild with one more file and no flags. */
#ifndef JS_RUNTIME_H
#define JS_RUNTIME_H
#include <math.h>
#include <stdlib.h>
#include <string.h>

typedef long long int js_int;
typedef int (*js_work_fn)(js_int* sz_arg, js_int* sz_res, js_int* sz_iw, js_int* sz_w);

#define JS_MAX(a, b) ((a) > (b) ? (a) : (b))

typedef struct {
    const double** arg;
    double** res;
    js_int* iw;
    double* w;
} Work;

/* Allocate work arrays large enough for both functions f and g; min_args covers the slots the
 * wrapper fills itself. Returns 0 (and leaves nothing allocated) when memory runs out. */
static inline int work_alloc(Work* wk, js_work_fn f, js_work_fn g, js_int min_args) {
    js_int a1, r1, i1, w1, a2, r2, i2, w2;
    f(&a1, &r1, &i1, &w1);
    g(&a2, &r2, &i2, &w2);
    wk->arg = (const double**)calloc(JS_MAX(JS_MAX(a1, a2), min_args), sizeof(double*));
    wk->res = (double**)calloc(JS_MAX(JS_MAX(r1, r2), 1), sizeof(double*));
    wk->iw = (js_int*)calloc(JS_MAX(JS_MAX(i1, i2), 1), sizeof(js_int));
    wk->w = (double*)calloc(JS_MAX(JS_MAX(w1, w2), 1), sizeof(double));
    if (wk->arg && wk->res && wk->iw && wk->w) return 1;
    free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
    return 0;
}

static inline void work_free(Work* wk) {
    free(wk->arg); free(wk->res); free(wk->iw); free(wk->w);
}

/* FMU state = a copy of the instance's n-byte state struct; each returns 0 on failure. */
static inline int state_copy_out(void** st, const void* s, size_t n) {
    if (*st == NULL) *st = malloc(n);
    if (*st == NULL) return 0;
    memcpy(*st, s, n);
    return 1;
}

static inline int state_serialize(void* bytes, size_t len, const void* st, size_t n) {
    if (len < n) return 0;
    memcpy(bytes, st, n);
    return 1;
}

static inline int state_deserialize(void** st, const void* bytes, size_t len, size_t n) {
    return len >= n && state_copy_out(st, bytes, n);
}

/* How many hyperperiods h_hyper fit in the communication step h; -1 unless a whole number >= 1. */
static inline long hyperperiods_in(double h, double h_hyper) {
    double steps = h / h_hyper;
    long n = lround(steps);
    if (n < 1 || fabs(steps - (double)n) > 1e-9 * (steps > 1 ? steps : 1)) return -1;
    return n;
}

#endif
