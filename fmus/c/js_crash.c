/* One line on stderr when FMU code kills the process (SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT):
 * which FMU's binary the faulting call stack runs in (found with dladdr on the backtrace), or the
 * FMUs loaded when no frame is in one, and the way out (--isolate). Then the signal's previous
 * action runs (pytest's faulthandler, or the default: the same exit status as without us). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <execinfo.h>
#include <signal.h>
#include <string.h>
#include <unistd.h>

#define JS_MAX_FMUS 64
#define JS_TEXT 512

static char js_paths[JS_MAX_FMUS][JS_TEXT];  /* each FMU binary's path, as dlopen was given it */
static char js_names[JS_MAX_FMUS][JS_TEXT];  /* "block (file.fmu)" */
static int js_count = 0;
static struct sigaction js_previous[32];
static const int js_signals[] = {SIGSEGV, SIGBUS, SIGILL, SIGFPE, SIGABRT};

static void js_say(const char *text) { (void)!write(2, text, strlen(text)); }

static const char *js_signal_name(int sig) {
    switch (sig) {
        case SIGSEGV: return "SIGSEGV";
        case SIGBUS: return "SIGBUS";
        case SIGILL: return "SIGILL";
        case SIGFPE: return "SIGFPE";
        default: return "SIGABRT";
    }
}

static int js_owner(const char *file) {
    for (int i = 0; i < js_count; i++) {
        if (file && strcmp(file, js_paths[i]) == 0) return i;
    }
    return -1;
}

static void js_handler(int sig, siginfo_t *info, void *context) {
    (void)info; (void)context;
    void *frames[64];
    int n = backtrace(frames, 64), who = -1;
    for (int i = 0; i < n && who < 0; i++) {
        Dl_info where;
        if (dladdr(frames[i], &where)) who = js_owner(where.dli_fname);
    }
    js_say("jointsim: fatal ");
    js_say(js_signal_name(sig));
    if (who >= 0) {
        js_say(" in the code of FMU ");
        js_say(js_names[who]);
    } else {
        js_say(" in native code (FMUs in this process:");
        for (int i = 0; i < js_count; i++) { js_say(" "); js_say(js_names[i]); }
        js_say(")");
    }
    js_say("; rerun with --isolate (FMUBlock(..., isolate=True)) to stop at the crash with the partial result\n");
    sigaction(sig, &js_previous[sig], NULL);
    raise(sig);
}

/* Report crashes inside the binary at ``path`` as FMU ``name``; the handlers are installed once. */
int js_crash_register(const char *path, const char *name) {
    if (js_count == 0) {
        struct sigaction action;
        memset(&action, 0, sizeof action);
        action.sa_sigaction = js_handler;
        action.sa_flags = SA_SIGINFO | SA_ONSTACK;
        sigemptyset(&action.sa_mask);
        void *warm[1];
        backtrace(warm, 1);  /* loads libgcc now: not inside a signal handler */
        for (unsigned i = 0; i < sizeof js_signals / sizeof js_signals[0]; i++)
            sigaction(js_signals[i], &action, &js_previous[js_signals[i]]);
    }
    if (js_owner(path) >= 0 || js_count == JS_MAX_FMUS) return js_count;
    strncpy(js_paths[js_count], path, JS_TEXT - 1);
    strncpy(js_names[js_count], name, JS_TEXT - 1);
    return ++js_count;
}
