/* The FMI 2.0 functions that the co-simulation (fmi2_export.c) and model-exchange (fmi2_me_export.c)
 * wrappers share: version queries, instantiation, freeing and the FMU-state copies. The including
 * file defines first: Inst (with fields cb and name), FMI2_KIND (fmi2CoSimulation or
 * fmi2ModelExchange), INST_STATE(in) (its State*), INST_WORK(in) (its Work*) and
 * static int inst_init(Inst*) (work arrays and start values; 0 when memory runs out); optionally
 * INST_ENTER_INIT(in) / INST_TERMINATE(in) (the call-sequence checks: an error message or NULL) with
 * static fmi2Status fail(Inst*, const char*). */
#ifndef FMI2_COMMON_H
#define FMI2_COMMON_H
#include "fmi2Functions.h"
#include "js_runtime.h"

const char* fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char* fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)c; (void)on; (void)n; (void)cat; return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions* cb, fmi2Boolean vis, fmi2Boolean log) {
    (void)res; (void)vis; (void)log;
    if (type != FMI2_KIND || guid == NULL || strcmp(guid, MODEL_GUID) != 0) return NULL;
    Inst* in = (Inst*)calloc(1, sizeof(Inst));
    if (!in) return NULL;
    if (cb) in->cb = *cb;
    strncpy(in->name, name ? name : "", sizeof(in->name) - 1);
    if (!inst_init(in)) { free(in); return NULL; }
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Inst* in = (Inst*)c;
    if (!in) return;
    work_free(INST_WORK(in)); free(in);
}

#ifdef INST_ENTER_INIT
fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    const char* err = INST_ENTER_INIT((Inst*)c);
    return err ? fail((Inst*)c, err) : fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) {
    const char* err = INST_TERMINATE((Inst*)c);
    return err ? fail((Inst*)c, err) : fmi2OK;
}
#else
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
#endif

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* st) {
    return state_copy_out(st, INST_STATE((Inst*)c), sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate st) {
    memcpy(INST_STATE((Inst*)c), st, sizeof(State)); return fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* st) { (void)c; free(*st); *st = NULL; return fmi2OK; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate st, size_t* n) {
    (void)c; (void)st; *n = sizeof(State); return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate st, fmi2Byte b[], size_t n) {
    (void)c; return state_serialize(b, n, st, sizeof(State)) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate* st) {
    (void)c; return state_deserialize(st, b, n, sizeof(State)) ? fmi2OK : fmi2Error;
}

#endif
