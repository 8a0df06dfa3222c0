/* A minimal FMI 3.0 co-simulation wrapper around reference_models.h (value reference NVR is time);
 * arrays: a value reference moves VR_SIZE[vr] values. */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "reference_models.h"

typedef struct { ModelState s; char name[128]; } Inst;

const char* fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n, const fmi3String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi3OK;
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
        fmi3Boolean vis, fmi3Boolean log, fmi3Boolean eventMode, fmi3Boolean earlyReturn,
        const fmi3ValueReference req[], size_t nreq, fmi3InstanceEnvironment env,
        fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback upd) {
    (void)res; (void)vis; (void)log; (void)eventMode; (void)earlyReturn; (void)req; (void)nreq;
    (void)env; (void)logMessage; (void)upd;
    if (token == NULL || strcmp(token, MODEL_GUID) != 0) return NULL;
    Inst* inst = (Inst*)calloc(1, sizeof(Inst));
    if (!inst) return NULL;
    strncpy(inst->name, name ? name : "", sizeof(inst->name) - 1);
    model_init(&inst->s);
    return inst;
}
void fmi3FreeInstance(fmi3Instance c) { free(c); }
fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean tolDef, fmi3Float64 tol,
        fmi3Float64 t0, fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop; ((Inst*)c)->s.time = t0; return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Inst* i = (Inst*)c; model_start(&i->s); model_outputs(&i->s); return fmi3OK;
}
fmi3Status fmi3EnterStepMode(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance c) { model_init(&((Inst*)c)->s); return fmi3OK; }
/* Copy the values of value references vr[] between r[] and v[] (nv values in all); 0 on a bad
 * reference or count. FROM_R: into v (a get), else from v (a set). BITS: a 64-bit integer, whose
 * exact bits live in its double slot (reference_models.h), else a value converted (TO_R on a set). */
#define COPY_VALUES(TYPE, FROM_R, TO_R, BITS)                                                   \
    size_t at = 0;                                                                               \
    for (size_t k = 0; k < n; k++) {                                                             \
        if (vr[k] == NVR && FROM_R) { if (at >= nv) return fmi3Error; ((TYPE*)v)[at++] = (TYPE)i->s.time; continue; } \
        if (vr[k] >= NVR) return fmi3Error;                                                      \
        for (int e = 0; e < VR_SIZE[vr[k]]; e++) {                                               \
            if (at >= nv) return fmi3Error;                                                      \
            double* slot = &i->s.r[VR_OFFSET[vr[k]] + e];                                        \
            if (BITS && FROM_R) memcpy(&((TYPE*)v)[at], slot, 8);                                \
            else if (BITS) memcpy(slot, &((const TYPE*)v)[at], 8);                               \
            else if (FROM_R) ((TYPE*)v)[at] = (TYPE)(*slot);                                     \
            else *slot = TO_R(((const TYPE*)v)[at]);                                             \
            at++;                                                                                \
        }                                                                                        \
    }                                                                                            \
    return at == nv ? fmi3OK : fmi3Error;
#define AS_DOUBLE(x) ((double)(x))
#define AS_FLAG(x) ((x) ? 1.0 : 0.0)

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 v[], size_t nv) {
    Inst* i = (Inst*)c; model_outputs(&i->s); COPY_VALUES(fmi3Float64, 1, AS_DOUBLE, 0)
}
fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 v[], size_t nv) {
    Inst* i = (Inst*)c; COPY_VALUES(fmi3Float64, 0, AS_DOUBLE, 0)
}
fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int32 v[], size_t nv) {
    Inst* i = (Inst*)c; model_outputs(&i->s); COPY_VALUES(fmi3Int32, 1, AS_DOUBLE, 0)
}
fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 v[], size_t nv) {
    Inst* i = (Inst*)c; COPY_VALUES(fmi3Int32, 0, AS_DOUBLE, 0)
}
fmi3Status fmi3GetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Int64 v[], size_t nv) {
    Inst* i = (Inst*)c; model_outputs(&i->s); COPY_VALUES(fmi3Int64, 1, AS_DOUBLE, 1)
}
fmi3Status fmi3SetInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int64 v[], size_t nv) {
    Inst* i = (Inst*)c; COPY_VALUES(fmi3Int64, 0, AS_DOUBLE, 1)
}
fmi3Status fmi3GetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 v[], size_t nv) {
    Inst* i = (Inst*)c; model_outputs(&i->s); COPY_VALUES(fmi3UInt64, 1, AS_DOUBLE, 1)
}
fmi3Status fmi3SetUInt64(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 v[], size_t nv) {
    Inst* i = (Inst*)c; COPY_VALUES(fmi3UInt64, 0, AS_DOUBLE, 1)
}
fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Boolean v[], size_t nv) {
    Inst* i = (Inst*)c; model_outputs(&i->s); COPY_VALUES(fmi3Boolean, 1, AS_FLAG, 0)
}
fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Boolean v[], size_t nv) {
    Inst* i = (Inst*)c; COPY_VALUES(fmi3Boolean, 0, AS_FLAG, 0)
}
fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet,
        fmi3Boolean* eventNeeded, fmi3Boolean* terminate, fmi3Boolean* early, fmi3Float64* last) {
    (void)noSet;
    Inst* i = (Inst*)c;
    int rc = model_do_step(&i->s, t, h);
    if (eventNeeded) *eventNeeded = fmi3False;
    if (terminate) *terminate = rc == 3 || rc == 4 ? fmi3True : fmi3False;
    if (early) *early = fmi3False;
    if (last) *last = i->s.time;
    return rc == 0 || rc >= 3 ? fmi3OK : (rc == 1 ? fmi3Error : fmi3Fatal);
}
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState* st) {
    if (*st == NULL) *st = malloc(sizeof(ModelState));
    memcpy(*st, &((Inst*)c)->s, sizeof(ModelState)); return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState st) {
    memcpy(&((Inst*)c)->s, st, sizeof(ModelState)); return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState* st) { (void)c; free(*st); *st = NULL; return fmi3OK; }
/* the reference models do not serialise their state (exported FMUs do): the one difference from
 * the shared fmi3_unsupported.c */
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState st, size_t* size) {
    (void)c; (void)st; (void)size; return fmi3Error;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState st, fmi3Byte out[], size_t size) {
    (void)c; (void)st; (void)out; (void)size; return fmi3Error;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte in[], size_t size, fmi3FMUState* st) {
    (void)c; (void)in; (void)size; (void)st; return fmi3Error;
}
