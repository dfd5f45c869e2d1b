/*
 * mastsway FMI 2.0 co-simulation runtime for Python slaves.
 *
 * The binary of every mastsway FMU (binaries/linux64/<modelIdentifier>.so).
 * It replaces the binary that pythonfmu ships, keeping pythonfmu's Python API
 * (Fmi2Slave: register_variable, get_real, set_real, do_step, log queue), and
 * fixes what that binary cannot do (see README.md in this folder):
 *
 *  - A Python exception never frees the slave twice: it is logged with its
 *    message and the call returns fmi2Error (pythonfmu 0.7: fmi2Fatal and a
 *    later crash of the host).
 *  - FMI 2.0's calling sequence is enforced: a call in the wrong state is
 *    refused with fmi2Error and a log message.
 *  - No link-time dependency on any libpython: in a Python host the host's
 *    interpreter is used; in any other host the runtime finds a CPython
 *    3.10+ with numpy and scipy at instantiation (MASTSWAY_FMU_PYTHON, the
 *    environment recorded in resources/mastsway_python.txt, python3 on
 *    PATH), loads its libpython into the global symbol scope and resolves
 *    the C API at run time (python_loader.c, python_api.h).
 *  - During the steps, inputs and outputs pass through the slave's value buffer
 *    without Python, and a model with a native step has its steps done in C:
 *    this file knows no model, only the table a model's C gives it
 *    (native_model.h), linked into that model's FMU's binary alone.
 *
 * The FMI types below are declared from the FMI 2.0 standard's definitions.
 */
#include "native_model.h"
#include "python_api.h"

#include <limits.h>
#include <stdint.h>
#include <math.h>
#include <stdarg.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

/* ---- FMI 2.0 types ------------------------------------------------------ */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;
typedef char fmi2Byte;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef enum {
    fmi2DoStepStatus, fmi2PendingStatus, fmi2LastSuccessfulTime, fmi2Terminated
} fmi2StatusKind;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status,
                                   fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

#define EXPORT __attribute__((visibility("default")))

/* ---- instance state ----------------------------------------------------- */
enum {
    ST_INSTANTIATED = 1 << 0,
    ST_INIT = 1 << 1,
    ST_STEP = 1 << 2,
    ST_TERMINATED = 1 << 3,
    ST_ERROR = 1 << 4,
    ST_FATAL = 1 << 5,
};
#define ST_ANY_BUT_FATAL (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

#define MAX_RATES 16

/* An instance (native_model.h: MastswayInstance, opaque to a model's native step). */
typedef struct MastswayInstance {
    char *name;
    char *resources;
    fmi2CallbackFunctions cb;
    int logging_on;
    int visible;
    int state;
    double last_time;
    double restored_time; /* time of a state set before fmi2SetupExperiment (NaN: none) */
    PyObject *cls;
    PyObject *inst;
    char **strings; /* buffers returned by fmi2GetString, valid until the next call */
    size_t n_strings;
    /* The last fmi2GetInteger, fmi2GetBoolean and fmi2GetString during the steps whose
     * references are all of kind K_KEPT (non-Real parameters): the references and the
     * values, returned again for the same request without Python (see keep_values). */
    struct {
        fmi2ValueReference *vr;
        size_t n;
        int *ints;     /* Integer, Boolean */
        char **strs;   /* String: ours until dropped */
    } kept[3];
    /* Input rates written here by fmi2SetRealInputDerivatives without a call into
     * Python (see rate_table): the slave's rate array, one entry per ramped input. */
    size_t n_rates;
    fmi2ValueReference rate_vr[MAX_RATES];
    double *rates;
    /* The slave's value buffer (see value_table): fmi2SetReal and fmi2GetReal of
     * inputs and outputs during the steps read and write it without Python. */
    double *values;
    size_t n_table;
    int32_t *slot;  /* by value reference: index into values, -1 if not there */
    uint8_t *kind;  /* by value reference: K_* bits */
    int stale;      /* an input an output depends on directly was set since publishing */
    /* The native step's kernel (native_model.h) for the step size kernel_h, made by
     * the model's `kernel` from the slave's answer; NULL with kernel_h set: none (the
     * FMU has no native step, or the slave or the model declined). */
    double kernel_h;
    double kernel_lo, kernel_hi; /* step sizes that resolve as kernel_h (set_kernel_step) */
    void *kernel;
    int lazy_stale; /* a native step left the outputs only Python computes unpublished */
} Comp;

/* This FMU's native step: the model's table if its C is linked into this binary, else
 * none (a weak reference: NULL). The runtime calls nothing of a model but this. */
extern const MastswayNativeStep mastsway_native_step __attribute__((weak, visibility("hidden")));

static const MastswayNativeStep *native_model(void) { return &mastsway_native_step; }

static pthread_mutex_t python_lock = PTHREAD_MUTEX_INITIALIZER;
static int python_ready = 0;

/* ---- live instances ------------------------------------------------------
 * Every instance this library created and has not freed. A call with any
 * other pointer (freed, never ours) returns fmi2Error without touching it;
 * the pointer is compared, never dereferenced. (A freed address that malloc
 * reuses for a new instance is live again: not detectable.) */
static pthread_mutex_t live_lock = PTHREAD_MUTEX_INITIALIZER;
static const void **live = NULL;
static size_t n_live = 0, cap_live = 0;

static int live_add(const void *c) {
    int ok = 1;
    pthread_mutex_lock(&live_lock);
    if (n_live == cap_live) {
        size_t cap = cap_live ? 2 * cap_live : 16;
        const void **grown = realloc(live, cap * sizeof *live);
        if (grown == NULL) ok = 0;
        else {
            live = grown;
            cap_live = cap;
        }
    }
    if (ok) live[n_live++] = c;
    pthread_mutex_unlock(&live_lock);
    return ok;
}

static void live_remove(const void *c) {
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < n_live; i++) {
        if (live[i] == c) {
            live[i] = live[--n_live];
            break;
        }
    }
    pthread_mutex_unlock(&live_lock);
}

static int is_live(const void *c) {
    int found = 0;
    if (c == NULL) return 0;
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < n_live && !found; i++) found = live[i] == c;
    pthread_mutex_unlock(&live_lock);
    return found;
}

/* ---- FMU states handed out ------------------------------------------------
 * Every fmi2FMUstate this library returned and has not freed, with the instance
 * that made it and the communication point it was taken at (a deserialized state:
 * the time its bytes carry, see STATE_MAGIC). Like the instances, a state pointer is
 * compared, never dereferenced, until it is found here: a bogus or freed pointer is
 * an fmi2Error, never a crash or a double decref. */
typedef struct {
    const void *state;
    const void *owner;
    double time;
} StateEntry;
static StateEntry *states = NULL;
static size_t n_states = 0, cap_states = 0;

static int state_add(const void *owner, const void *state, double time) {
    int ok = 1;
    pthread_mutex_lock(&live_lock);
    if (n_states == cap_states) {
        size_t cap = cap_states ? 2 * cap_states : 16;
        StateEntry *grown = realloc(states, cap * sizeof *states);
        if (grown == NULL) ok = 0;
        else {
            states = grown;
            cap_states = cap;
        }
    }
    if (ok) {
        states[n_states].state = state;
        states[n_states].owner = owner;
        states[n_states].time = time;
        n_states++;
    }
    pthread_mutex_unlock(&live_lock);
    return ok;
}

/* 1 and the entry's time if ``state`` is one of ours (removed if ``take``), else 0. */
static int state_find(const void *state, double *time, int take) {
    int found = 0;
    if (state == NULL) return 0;
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < n_states; i++) {
        if (states[i].state == state) {
            found = 1;
            if (time != NULL) *time = states[i].time;
            if (take) states[i] = states[--n_states];
            break;
        }
    }
    pthread_mutex_unlock(&live_lock);
    return found;
}

/* Every state ``owner`` made, removed; returned for the caller to release. */
static size_t states_of(const void *owner, const void **out, size_t max) {
    size_t n = 0;
    pthread_mutex_lock(&live_lock);
    for (size_t i = 0; i < n_states;) {
        if (states[i].owner == owner && n < max) {
            out[n++] = states[i].state;
            states[i] = states[--n_states];
        } else {
            i++;
        }
    }
    pthread_mutex_unlock(&live_lock);
    return n;
}

/* ---- logging ------------------------------------------------------------ */
static void log_text(Comp *c, fmi2Status status, const char *category, const char *text) {
    if (c == NULL || !is_live(c) || c->cb.logger == NULL) return;
    /* Messages below warning only with debug logging on; problems always. */
    if (status < fmi2Warning && !c->logging_on) return;
    c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", text);
}

static void log_vfmt(Comp *c, fmi2Status status, const char *fmt, va_list ap) {
    char buf[4096];
    vsnprintf(buf, sizeof buf, fmt, ap);
    log_text(c, status, status >= fmi2Error ? "logStatusError" : "logAll", buf);
}

static void log_fmt(Comp *c, fmi2Status status, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    log_vfmt(c, status, fmt, ap);
    va_end(ap);
}

static const char *state_name(int state) {
    switch (state) {
    case ST_INSTANTIATED: return "instantiated";
    case ST_INIT: return "initialization mode";
    case ST_STEP: return "step mode";
    case ST_TERMINATED: return "terminated";
    case ST_ERROR: return "error";
    default: return "fatal";
    }
}

/* Two communication points that differ by rounding only (1e-9 relative, absolute
 * below 1 s); false if either is not finite. */
static int same_time(double a, double b) {
    return isfinite(a) && isfinite(b) && fabs(a - b) <= 1e-9 * fmax(1.0, fabs(b));
}

/* Refuse a call that FMI 2.0 does not allow in the current state. */
static int allowed(Comp *c, const char *function, int states) {
    if (c == NULL || !is_live(c)) return 0; /* freed or not ours: nothing to log to */
    if (c->state & states) return 1;
    log_fmt(c, fmi2Error, "%s: not allowed in state '%s'", function, state_name(c->state));
    return 0;
}

/* Attribute names of the per-step calls as Python strings, made once per
 * process (with the GIL held, which orders their creation) and kept: each
 * call then looks its method up without building a string. */
enum { N_GET_REAL, N_GET_INTEGER, N_GET_BOOLEAN, N_GET_STRING, N_SET_REAL, N_SET_INTEGER,
       N_SET_BOOLEAN, N_SET_STRING, N_DO_STEP, N_LOG_QUEUE, N_STEP_AND_PUBLISH, N_NAMES };
static const char *const name_text[N_NAMES] = {
    "get_real", "get_integer", "get_boolean", "get_string", "set_real", "set_integer",
    "set_boolean", "set_string", "do_step", "log_queue", "_step_and_publish"};
static PyObject *name_object[N_NAMES];

static PyObject *py_name(int which) { /* GIL held; NULL with an exception if out of memory */
    if (name_object[which] == NULL) name_object[which] = PyUnicode_FromString(name_text[which]);
    return name_object[which];
}

/* Forward the slave's queued log messages (pythonfmu's LogMsg objects).
 * Returns how many were at error level or above. Call with the GIL held and
 * no Python exception pending. */
static int drain_log(Comp *c) {
    int errors = 0;
    PyObject *name = py_name(N_LOG_QUEUE);
    PyObject *queue = name ? PyObject_GetAttr(c->inst, name) : NULL;
    Py_ssize_t n = queue != NULL ? PyList_Size(queue) : -1; /* -1: not a list */
    if (n <= 0) { /* nothing logged (every step, nearly always), or not a list */
        PyErr_Clear();
        Py_XDECREF(queue);
        return 0;
    }
    for (Py_ssize_t i = 0; i < n; i++) {
        PyObject *m = PyList_GetItem(queue, i); /* borrowed */
        PyObject *st = PyObject_GetAttrString(m, "status");
        PyObject *cat = PyObject_GetAttrString(m, "category");
        PyObject *msg = PyObject_GetAttrString(m, "msg");
        long status = st ? PyLong_AsLong(st) : (long)fmi2Error;
        if (PyErr_Occurred()) {
            PyErr_Clear();
            status = fmi2Error;
        }
        const char *category = cat ? PyUnicode_AsUTF8(cat) : NULL; /* NULL: not a str */
        if (category == NULL) PyErr_Clear();
        PyObject *msg_str = msg ? PyObject_Str(msg) : NULL;
        const char *text = msg_str ? PyUnicode_AsUTF8(msg_str) : NULL;
        if (text == NULL) {
            PyErr_Clear();
            text = "(unreadable log message)";
        }
        if (status < fmi2OK || status > fmi2Pending) status = fmi2Error;
        if (status >= fmi2Error) errors++;
        log_text(c, (fmi2Status)status, category ? category : "logAll", text);
        Py_XDECREF(msg_str);
        Py_XDECREF(st);
        Py_XDECREF(cat);
        Py_XDECREF(msg);
    }
    PyList_SetSlice(queue, 0, n, NULL);
    Py_DECREF(queue);
    PyErr_Clear();
    return errors;
}

/* Finish a Python call: forward logs; on an exception log it (unless the
 * slave already said why) and enter the error state. GIL held. */
static fmi2Status finish(Comp *c, PyObject *result, const char *function) {
    PyObject *type = NULL, *value = NULL, *tb = NULL;
    if (result == NULL) PyErr_Fetch(&type, &value, &tb);
    int errors = drain_log(c);
    if (result != NULL) return fmi2OK;
    if (errors == 0) {
        PyErr_NormalizeException(&type, &value, &tb);
        PyObject *text = value ? PyObject_Str(value) : NULL;
        const char *msg = text ? PyUnicode_AsUTF8(text) : NULL;
        PyObject *tname = type ? PyObject_GetAttrString(type, "__name__") : NULL;
        const char *name = tname ? PyUnicode_AsUTF8(tname) : NULL;
        log_fmt(c, fmi2Error, "%s: %s: %s", function, name ? name : "exception",
                msg ? msg : "(no message)");
        Py_XDECREF(tname);
        Py_XDECREF(text);
        PyErr_Clear();
    }
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    c->state = ST_ERROR;
    return fmi2Error;
}

/* ---- Python start-up ---------------------------------------------------- */
static char *read_first_line(const char *dir, const char *file) {
    size_t n = strlen(dir) + strlen(file) + 2;
    char *path = malloc(n);
    if (path == NULL) return NULL;
    snprintf(path, n, "%s/%s", dir, file);
    FILE *f = fopen(path, "r");
    free(path);
    if (f == NULL) return NULL;
    char buf[4096];
    char *line = fgets(buf, sizeof buf, f);
    fclose(f);
    if (line == NULL) return NULL;
    buf[strcspn(buf, "\r\n")] = '\0';
    return strdup(buf);
}

/* Make Python usable (once per process, python_loader.c). Returns 0 on
 * success. `report` says which Python runs, or every candidate tried and why
 * each was refused; `warn` is set when a candidate was refused before the
 * one that runs. */
static int ensure_python(const char *resources, char *report, size_t n_report, int *warn) {
    int rc = 0;
    *warn = 0;
    if (n_report) report[0] = '\0';
    pthread_mutex_lock(&python_lock);
    if (!python_ready) {
        rc = mastsway_python_start(resources, report, n_report, warn);
        if (rc == 0) python_ready = 1;
    }
    pthread_mutex_unlock(&python_lock);
    return rc;
}

/* The slave's module, with the packages the FMU bundles, imported from its own folder
 * by its bundle loader (resources/mastsway_bundle.py, fmu_src/fmubuild/bundle_loader.py),
 * run as a private module: each package whole at its first use in the process (the
 * host may delete the folder while the modules stay imported for the next FMU), a copy
 * imported before compared with the FMU's own, and sys.path left as it is (a folder of
 * an FMU on it, deleted, could be made again by another user and imported from).
 * NULL with a Python exception on failure. GIL held. */
static PyObject *load_slave_module(const char *resources, const char *module_name) {
    size_t n = strlen(resources) + sizeof "/mastsway_bundle.py";
    char *path = malloc(n);
    if (path == NULL) return NULL; /* reported as an unknown error */
    snprintf(path, n, "%s/mastsway_bundle.py", resources);
    PyObject *util = PyImport_ImportModule("importlib.util");
    PyObject *spec = util ? PyObject_CallMethod(util, "spec_from_file_location", "ss",
                                                "_mastsway_bundle", path)
                          : NULL;
    free(path);
    PyObject *loader_module =
        spec && spec != Py_None ? PyObject_CallMethod(util, "module_from_spec", "O", spec) : NULL;
    PyObject *loader = loader_module ? PyObject_GetAttrString(spec, "loader") : NULL;
    PyObject *done = loader ? PyObject_CallMethod(loader, "exec_module", "O", loader_module) : NULL;
    PyObject *module =
        done ? PyObject_CallMethod(loader_module, "load", "ss", resources, module_name) : NULL;
    Py_XDECREF(done);
    Py_XDECREF(loader);
    Py_XDECREF(loader_module);
    Py_XDECREF(spec);
    Py_XDECREF(util);
    return module;
}

/* Create the slave object: cls(instance_name=..., resources=..., visible=...). */
static PyObject *new_instance(Comp *c) {
    PyObject *args = PyTuple_New(0);
    PyObject *kwargs = Py_BuildValue("{s:s,s:s,s:N}", "instance_name", c->name, "resources",
                                     c->resources, "visible", PyBool_FromLong(c->visible));
    PyObject *inst = (args && kwargs) ? PyObject_Call(c->cls, args, kwargs) : NULL;
    Py_XDECREF(args);
    Py_XDECREF(kwargs);
    return inst;
}

static char *uri_to_path(const char *uri) {
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    }
    char *out = malloc(strlen(p) + 1);
    if (out == NULL) return NULL;
    char *o = out;
    for (; *p; p++) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            *o++ = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            *o++ = *p;
        }
    }
    *o = '\0';
    size_t n = strlen(out);
    while (n > 1 && out[n - 1] == '/') out[--n] = '\0';
    return out;
}

static void free_strings(Comp *c) {
    for (size_t i = 0; i < c->n_strings; i++) free(c->strings[i]);
    free(c->strings);
    c->strings = NULL;
    c->n_strings = 0;
}

static void drop_kept_type(Comp *c, int t) {
    for (size_t i = 0; c->kept[t].strs != NULL && i < c->kept[t].n; i++)
        free(c->kept[t].strs[i]);
    free(c->kept[t].vr);
    free(c->kept[t].ints);
    free(c->kept[t].strs);
    c->kept[t].vr = NULL;
    c->kept[t].ints = NULL;
    c->kept[t].strs = NULL;
    c->kept[t].n = 0;
}

static void drop_kept(Comp *c) {
    for (int t = 0; t < 3; t++) drop_kept_type(c, t);
}

static void drop_kernel(Comp *c) {
    drop_kept(c); /* whatever drops a kernel (a restore, a reset) may change them too */
    if (c->kernel != NULL && native_model() != NULL) native_model()->drop(c->kernel);
    c->kernel = NULL;
    c->kernel_h = c->kernel_lo = c->kernel_hi = NAN;
    c->lazy_stale = 0;
}

static void drop_value_table(Comp *c) {
    drop_kernel(c);
    free(c->slot);
    free(c->kind);
    c->slot = NULL;
    c->kind = NULL;
    c->values = NULL;
    c->n_table = 0;
    c->stale = 0;
}

static void free_comp(Comp *c) {
    if (c == NULL) return;
    live_remove(c);
    free_strings(c);
    drop_value_table(c);
    free(c->name);
    free(c->resources);
    free(c);
}

/* The GUID the host passes (from the modelDescription it read) must be the one
 * written at build time next to this binary (resources/mastsway_guid.txt):
 * otherwise the description does not belong to this FMU. */
static int guid_matches(Comp *c, const char *guid) {
    char *built = read_first_line(c->resources, "mastsway_guid.txt");
    int ok = built != NULL && guid != NULL && strcmp(built, guid) == 0;
    if (built == NULL)
        log_fmt(c, fmi2Error, "fmi2Instantiate: resources/mastsway_guid.txt is missing: cannot "
                              "check the GUID");
    else if (!ok)
        log_fmt(c, fmi2Error, "fmi2Instantiate: GUID '%.100s' does not match this FMU's "
                              "'%.100s' (the modelDescription.xml belongs to another build)",
                guid ? guid : "(null)", built);
    free(built);
    return ok;
}

/* ---- FMI 2.0 API -------------------------------------------------------- */
EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

EXPORT fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType,
                                     fmi2String fmuGUID, fmi2String fmuResourceLocation,
                                     const fmi2CallbackFunctions *functions,
                                     fmi2Boolean visible, fmi2Boolean loggingOn) {
    if (functions == NULL) return NULL;
    Comp *c = calloc(1, sizeof(Comp));
    if (c == NULL) return NULL;
    if (!live_add(c)) {
        free(c);
        return NULL;
    }
    c->cb = *functions;
    c->name = strdup(instanceName ? instanceName : "");
    c->logging_on = loggingOn;
    c->visible = visible;
    c->state = ST_INSTANTIATED;
    c->restored_time = NAN;
    if (fmuType != fmi2CoSimulation) {
        log_fmt(c, fmi2Error, "fmi2Instantiate: only co-simulation is supported");
        free_comp(c);
        return NULL;
    }
    if (fmuResourceLocation == NULL) {
        log_fmt(c, fmi2Error, "fmi2Instantiate: no resource location given");
        free_comp(c);
        return NULL;
    }
    c->resources = uri_to_path(fmuResourceLocation);
    char report[4000] = "";
    int warn = 0;
    if (c->resources == NULL) {
        log_fmt(c, fmi2Error, "fmi2Instantiate: out of memory");
        free_comp(c);
        return NULL;
    }
    if (!guid_matches(c, fmuGUID)) {
        free_comp(c);
        return NULL;
    }
    if (ensure_python(c->resources, report, sizeof report, &warn) != 0) {
        log_fmt(c, fmi2Error, "fmi2Instantiate: %s", report);
        free_comp(c);
        return NULL;
    }
    if (report[0]) log_fmt(c, warn ? fmi2Warning : fmi2OK, "fmi2Instantiate: %s", report);
    char *module_name = read_first_line(c->resources, "slavemodule.txt");
    char *class_name = read_first_line(c->resources, "slaveclass.txt");
    if (module_name == NULL || class_name == NULL) {
        log_fmt(c, fmi2Error, "fmi2Instantiate: resources/slavemodule.txt or slaveclass.txt "
                              "missing in '%s'", c->resources);
        free(module_name);
        free(class_name);
        free_comp(c);
        return NULL;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    int ok = 0;
    PyObject *module = load_slave_module(c->resources, module_name);
    if (module != NULL) c->cls = PyObject_GetAttrString(module, class_name);
    Py_XDECREF(module);
    if (c->cls != NULL) c->inst = new_instance(c);
    if (c->inst != NULL) {
        ok = 1;
        drain_log(c);
    } else {
        PyObject *type, *value, *tb;
        PyErr_Fetch(&type, &value, &tb);
        PyErr_NormalizeException(&type, &value, &tb);
        PyObject *text = value ? PyObject_Str(value) : NULL;
        const char *msg = text ? PyUnicode_AsUTF8(text) : NULL;
        log_fmt(c, fmi2Error, "fmi2Instantiate: cannot create %s.%s: %s", module_name,
                class_name, msg ? msg : "unknown error");
        Py_XDECREF(text);
        Py_XDECREF(type);
        Py_XDECREF(value);
        Py_XDECREF(tb);
        PyErr_Clear();
        Py_CLEAR(c->cls);
    }
    PyGILState_Release(gil);
    free(module_name);
    free(class_name);
    if (!ok) {
        free_comp(c);
        return NULL;
    }
    return c;
}

EXPORT void fmi2FreeInstance(fmi2Component comp) {
    Comp *c = (Comp *)comp;
    if (c == NULL || !is_live(c)) return; /* freed twice or not ours: ignored */
    PyGILState_STATE gil = PyGILState_Ensure();
    const void *left[64];
    size_t n;
    while ((n = states_of(c, left, 64)) > 0) /* states not freed by the host */
        for (size_t i = 0; i < n; i++) Py_DECREF((PyObject *)left[i]);
    Py_CLEAR(c->inst);
    Py_CLEAR(c->cls);
    PyGILState_Release(gil);
    free_comp(c);
}

EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn,
                                      size_t nCategories, const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SetDebugLogging", ST_ANY_BUT_FATAL)) return fmi2Error;
    c->logging_on = loggingOn;
    return fmi2OK;
}

EXPORT fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                                      fmi2Real tolerance, fmi2Real startTime,
                                      fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        log_fmt(c, fmi2Error, "fmi2SetupExperiment: start time %g is not finite", startTime);
        c->state = ST_ERROR;
        return fmi2Error;
    }
    if (isfinite(c->restored_time) && !same_time(startTime, c->restored_time)) {
        /* the experiment would start at one time with a state taken at another */
        log_fmt(c, fmi2Error, "fmi2SetupExperiment: start time %.17g s, but the FMU state set "
                              "before puts the FMU at %.17g s: set the state after "
                              "fmi2SetupExperiment, or start the experiment at its time",
                startTime, c->restored_time);
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *stop = stopTimeDefined ? PyFloat_FromDouble(stopTime) : (Py_INCREF(Py_None), Py_None);
    PyObject *tol = toleranceDefined ? PyFloat_FromDouble(tolerance) : (Py_INCREF(Py_None), Py_None);
    PyObject *r = PyObject_CallMethod(c->inst, "setup_experiment", "dOO", startTime, stop, tol);
    Py_XDECREF(stop);
    Py_XDECREF(tol);
    fmi2Status st = finish(c, r, "fmi2SetupExperiment");
    Py_XDECREF(r);
    PyGILState_Release(gil);
    if (st == fmi2OK) c->last_time = startTime;
    return st;
}

/* The slave's input-rate array, for fmi2SetRealInputDerivatives to write into
 * directly: its `_input_rate_buffer()` returns [address of the float64 data,
 * value reference of each ramped input in array order]. The slave keeps that
 * array (never rebound) as long as the instance lives; Reset drops the table.
 * A slave without the method, or with an unusable answer, keeps the Python path. */
static void rate_table(Comp *c) {
    c->n_rates = 0;
    c->rates = NULL;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *r = PyObject_HasAttrString(c->inst, "_input_rate_buffer")
                      ? PyObject_CallMethod(c->inst, "_input_rate_buffer", NULL)
                      : NULL;
    PyObject *seq = r ? PySequence_List(r) : NULL;
    Py_ssize_t n = seq ? PyList_Size(seq) : -1;
    if (n >= 2 && n - 1 <= MAX_RATES) {
        double *address = PyLong_AsVoidPtr(PyList_GetItem(seq, 0));
        size_t k = 0;
        for (Py_ssize_t i = 1; i < n && !PyErr_Occurred(); i++, k++) {
            long vr = PyLong_AsLong(PyList_GetItem(seq, i));
            if (vr < 0 || (unsigned long)vr > 0xFFFFFFFFul) break;
            c->rate_vr[k] = (fmi2ValueReference)vr;
        }
        if (!PyErr_Occurred() && address != NULL && k == (size_t)(n - 1)) {
            c->rates = address;
            c->n_rates = k;
        }
    }
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyErr_Clear();
    PyGILState_Release(gil);
}

/* The slave's value buffer: its `_value_buffer()` returns [address of the float64
 * data, n, slot of value reference 0..n-1 (-1: none), kind of each (K_* bits)]. The
 * slave keeps the array for the instance's life, writes its outputs into it after
 * every call that can change them, and reads its inputs from it; slot 0 counts the
 * sets of inputs. A slave without the method, or an unusable answer: the Python path. */
static void value_table(Comp *c) {
    drop_value_table(c);
    const char *off = getenv("MASTSWAY_FMU_NO_VALUE_BUFFER"); /* tests compare both paths */
    if (off != NULL && off[0] != '\0' && strcmp(off, "0") != 0) return;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *r = PyObject_HasAttrString(c->inst, "_value_buffer")
                      ? PyObject_CallMethod(c->inst, "_value_buffer", NULL)
                      : NULL;
    PyObject *seq = r ? PySequence_List(r) : NULL;
    Py_ssize_t len = seq ? PyList_Size(seq) : -1;
    long n = len >= 2 ? PyLong_AsLong(PyList_GetItem(seq, 1)) : -1;
    if (!PyErr_Occurred() && n > 0 && n < 100000 && len == 2 + 2 * n) {
        double *address = PyLong_AsVoidPtr(PyList_GetItem(seq, 0));
        int32_t *slot = malloc((size_t)n * sizeof *slot);
        uint8_t *kind = malloc((size_t)n);
        int ok = address != NULL && slot != NULL && kind != NULL && !PyErr_Occurred();
        for (long i = 0; ok && i < n; i++) {
            long sl = PyLong_AsLong(PyList_GetItem(seq, 2 + i));
            long k = PyLong_AsLong(PyList_GetItem(seq, 2 + n + i));
            ok = !PyErr_Occurred() && sl >= -1 && sl < 1000000 && k >= 0 && k < 256 &&
                 (sl >= 0) == ((k & 63) != 0) && (!(k & K_KEPT) || k == K_KEPT) &&
                 (!(k & K_INTEGER) || (k & K_ANY_OUTPUT) != 0);
            if (ok) {
                slot[i] = (int32_t)sl;
                kind[i] = (uint8_t)k;
            }
        }
        if (ok) {
            c->values = address;
            c->slot = slot;
            c->kind = kind;
            c->n_table = (size_t)n;
        } else {
            free(slot);
            free(kind);
        }
    }
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyErr_Clear();
    PyGILState_Release(gil);
}

static fmi2Status call_method(Comp *c, const char *method, const char *function) {
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *r = PyObject_CallMethod(c->inst, method, NULL);
    fmi2Status st = finish(c, r, function);
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return st;
}

EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    fmi2Status st = call_method(c, "enter_initialization_mode", "fmi2EnterInitializationMode");
    if (st == fmi2OK) c->state = ST_INIT;
    return st;
}

EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2ExitInitializationMode", ST_INIT)) return fmi2Error;
    fmi2Status st = call_method(c, "exit_initialization_mode", "fmi2ExitInitializationMode");
    if (st == fmi2OK) {
        c->state = ST_STEP;
        rate_table(c);
        value_table(c);
    }
    return st;
}

EXPORT fmi2Status fmi2Terminate(fmi2Component comp) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2Terminate", ST_STEP)) return fmi2Error;
    fmi2Status st = call_method(c, "terminate", "fmi2Terminate");
    if (st == fmi2OK) c->state = ST_TERMINATED;
    return st;
}

EXPORT fmi2Status fmi2Reset(fmi2Component comp) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2Reset", ST_ANY_BUT_FATAL)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *inst = new_instance(c);
    fmi2Status st;
    if (inst == NULL) {
        st = finish(c, NULL, "fmi2Reset"); /* old instance kept for its log */
    } else {
        c->n_rates = 0; /* the old instance's rate array goes with it */
        c->rates = NULL;
        drop_value_table(c); /* and its value buffer */
        Py_SETREF(c->inst, inst);
        drain_log(c);
        c->state = ST_INSTANTIATED;
        c->last_time = 0.0;
        c->restored_time = NAN;
        st = fmi2OK;
    }
    PyGILState_Release(gil);
    return st;
}

/* ---- get and set -------------------------------------------------------- */
#define GET_STATES (ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)
#define SET_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP)

static PyObject *vr_list(const fmi2ValueReference vr[], size_t nvr) {
    PyObject *list = PyList_New((Py_ssize_t)nvr);
    if (list == NULL) return NULL;
    for (size_t i = 0; i < nvr; i++) PyList_SetItem(list, (Py_ssize_t)i, PyLong_FromUnsignedLong(vr[i]));
    return list;
}

typedef enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING } VarType;
static const int getter_name[] = {N_GET_REAL, N_GET_INTEGER, N_GET_BOOLEAN, N_GET_STRING};
static const int setter_name[] = {N_SET_REAL, N_SET_INTEGER, N_SET_BOOLEAN, N_SET_STRING};

/* Whether every reference is of kind K_KEPT, during the steps. */
static int all_kept(const Comp *c, const fmi2ValueReference vr[], size_t nvr) {
    if (c->values == NULL || c->state != ST_STEP) return 0;
    for (size_t i = 0; i < nvr; i++)
        if (vr[i] >= c->n_table || !(c->kind[vr[i]] & K_KEPT)) return 0;
    return 1;
}

/* The values of the last request of this type, if it was this one (kept_values). */
static int kept_values(Comp *c, VarType type, const fmi2ValueReference vr[], size_t nvr,
                       void *out) {
    int t = (int)type - 1;
    if (t < 0 || c->kept[t].vr == NULL || c->kept[t].n != nvr || c->state != ST_STEP ||
        memcmp(c->kept[t].vr, vr, nvr * sizeof *vr) != 0)
        return 0;
    for (size_t i = 0; i < nvr; i++) {
        if (type == T_STRING) ((fmi2String *)out)[i] = c->kept[t].strs[i];
        else ((int *)out)[i] = c->kept[t].ints[i];
    }
    return 1;
}

/* Keep what a request of non-Real parameters read (hosts such as libcosim read every
 * Integer and String variable at every step; these change only through a set or a
 * restore, both of which drop what is kept). Nothing is kept if memory runs out. */
static void keep_values(Comp *c, VarType type, const fmi2ValueReference vr[], size_t nvr,
                        const void *out) {
    int t = (int)type - 1;
    if (t < 0 || !all_kept(c, vr, nvr)) return;
    drop_kept_type(c, t);
    fmi2ValueReference *refs = malloc(nvr * sizeof *refs);
    int *ints = type == T_STRING ? NULL : malloc(nvr * sizeof *ints);
    char **strs = type == T_STRING ? calloc(nvr, sizeof *strs) : NULL;
    int ok = refs != NULL && (type == T_STRING ? strs != NULL : ints != NULL);
    for (size_t i = 0; ok && i < nvr; i++) {
        refs[i] = vr[i];
        if (type == T_STRING) ok = (strs[i] = strdup(((const fmi2String *)out)[i])) != NULL;
        else ints[i] = ((const int *)out)[i];
    }
    if (!ok) {
        for (size_t i = 0; strs != NULL && i < nvr; i++) free(strs[i]);
        free(refs);
        free(ints);
        free(strs);
        return;
    }
    c->kept[t].vr = refs;
    c->kept[t].n = nvr;
    c->kept[t].ints = ints;
    c->kept[t].strs = strs;
    /* a String request returns the kept copies from now on: the same text */
    for (size_t i = 0; type == T_STRING && i < nvr; i++) ((fmi2String *)out)[i] = strs[i];
}

static fmi2Status get_values(Comp *c, const char *function, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, void *out) {
    if (!allowed(c, function, GET_STATES)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || out == NULL) {
        log_fmt(c, fmi2Error, "%s: null array", function);
        return fmi2Error;
    }
    if (type != T_REAL && kept_values(c, type, vr, nvr, out)) return fmi2OK;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *refs = vr_list(vr, nvr);
    PyObject *name = py_name(getter_name[type]);
    PyObject *r = refs && name ? PyObject_CallMethodObjArgs(c->inst, name, refs, NULL) : NULL;
    Py_XDECREF(refs);
    fmi2Status st = finish(c, r, function);
    if (st == fmi2OK) {
        PyObject *seq = PySequence_List(r);
        if (seq == NULL || (size_t)PyList_Size(seq) != nvr) {
            PyErr_Clear();
            log_fmt(c, fmi2Error, "%s: slave returned a wrong number of values", function);
            c->state = ST_ERROR;
            st = fmi2Error;
        } else {
            if (type == T_STRING) free_strings(c);
            if (type == T_STRING) c->strings = calloc(nvr, sizeof(char *));
            for (size_t i = 0; i < nvr && st == fmi2OK; i++) {
                PyObject *item = PyList_GetItem(seq, (Py_ssize_t)i);
                switch (type) {
                case T_REAL: ((fmi2Real *)out)[i] = PyFloat_AsDouble(item); break;
                case T_INTEGER: ((fmi2Integer *)out)[i] = (fmi2Integer)PyLong_AsLong(item); break;
                case T_BOOLEAN: ((fmi2Boolean *)out)[i] = PyObject_IsTrue(item) == 1; break;
                case T_STRING: {
                    const char *s = PyUnicode_AsUTF8(item); /* NULL (TypeError): not a str */
                    c->strings[i] = strdup(s ? s : "");
                    c->n_strings = i + 1;
                    ((fmi2String *)out)[i] = c->strings[i];
                    break;
                }
                }
                if (PyErr_Occurred()) {
                    PyErr_Clear();
                    log_fmt(c, fmi2Error, "%s: value reference %u has the wrong type", function,
                            vr[i]);
                    c->state = ST_ERROR;
                    st = fmi2Error;
                }
            }
        }
        Py_XDECREF(seq);
    }
    Py_XDECREF(r);
    PyGILState_Release(gil);
    if (st == fmi2OK && type != T_REAL) keep_values(c, type, vr, nvr, out);
    return st;
}

static fmi2Status set_values(Comp *c, const char *function, VarType type,
                             const fmi2ValueReference vr[], size_t nvr, const void *in) {
    if (!allowed(c, function, SET_STATES)) return fmi2Error;
    if (nvr == 0 || vr == NULL || in == NULL) {
        drop_kept(c);
        if (nvr == 0) return fmi2OK;
        log_fmt(c, fmi2Error, "%s: null array", function);
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *refs = vr_list(vr, nvr);
    PyObject *values = PyList_New((Py_ssize_t)nvr);
    for (size_t i = 0; values != NULL && i < nvr; i++) {
        PyObject *v = NULL;
        switch (type) {
        case T_REAL: v = PyFloat_FromDouble(((const fmi2Real *)in)[i]); break;
        case T_INTEGER: v = PyLong_FromLong(((const fmi2Integer *)in)[i]); break;
        case T_BOOLEAN: v = PyBool_FromLong(((const fmi2Boolean *)in)[i]); break;
        case T_STRING: {
            const char *s = ((const fmi2String *)in)[i];
            v = PyUnicode_DecodeUTF8(s ? s : "", (Py_ssize_t)strlen(s ? s : ""), "replace");
            break;
        }
        }
        PyList_SetItem(values, (Py_ssize_t)i, v);
    }
    /* A set through Python may change a kept value: dropped only now, when the
     * arguments are Python's own copies (a String argument may be a pointer a kept
     * fmi2GetString returned, freed by the drop). */
    drop_kept(c);
    PyObject *name = py_name(setter_name[type]);
    PyObject *r = (refs && values && name)
                      ? PyObject_CallMethodObjArgs(c->inst, name, refs, values, NULL)
                      : NULL;
    Py_XDECREF(refs);
    Py_XDECREF(values);
    fmi2Status st = finish(c, r, function);
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return st;
}

/* Whether every reference is in the value buffer with one of the `kinds` bits, and
 * an Integer output (K_INTEGER) exactly when `kinds` has that bit. */
static int all_in_buffer(const Comp *c, const fmi2ValueReference vr[], size_t nvr, int kinds) {
    if (c->values == NULL || c->state != ST_STEP || vr == NULL) return 0;
    int integer = kinds & K_INTEGER;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= c->n_table) return 0;
        int k = c->kind[vr[i]];
        if (!(k & kinds & ~K_INTEGER) || (k & K_INTEGER) != integer) return 0;
    }
    return 1;
}

/* Before outputs are read from the buffer: an output may depend on an input set
 * since publishing, or a native step left it to Python; publish it first (in C when
 * the model can, else through Python: only the lazy ones if no input was set). */
static fmi2Status fresh_outputs(Comp *c, const fmi2ValueReference vr[], size_t nvr,
                                const char *function) {
    if (c->stale && c->kernel != NULL && native_model()->publish != NULL) {
        native_model()->publish(c->kernel, c->values); /* the model's own, in C */
        c->stale = 0;
    }
    if (c->stale || c->lazy_stale) {
        int need = (c->stale ? K_FED : 0) | (c->lazy_stale ? K_LAZY : 0), publish = 0;
        for (size_t i = 0; i < nvr && !publish; i++) publish = (c->kind[vr[i]] & need) != 0;
        if (publish) {
            fmi2Status st = call_method(c, c->stale ? "_publish" : "_publish_lazy", function);
            if (st != fmi2OK) return st;
            c->stale = 0;
            c->lazy_stale = 0;
        }
    }
    return fmi2OK;
}

EXPORT fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                              fmi2Real value[]) {
    Comp *c = (Comp *)comp;
    if (is_live(c) && value != NULL &&
        all_in_buffer(c, vr, nvr, K_INPUT | K_FEEDS | K_OUTPUT | K_FED | K_CONST)) {
        fmi2Status st = fresh_outputs(c, vr, nvr, "fmi2GetReal");
        if (st != fmi2OK) return st;
        const double *v = c->values;
        for (size_t i = 0; i < nvr; i++) value[i] = v[c->slot[vr[i]]];
        return fmi2OK;
    }
    return get_values(c, "fmi2GetReal", T_REAL, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Integer value[]) {
    Comp *c = (Comp *)comp;
    /* Integer outputs during the steps: from the buffer, where they are held as doubles */
    if (is_live(c) && value != NULL && all_in_buffer(c, vr, nvr, K_ANY_OUTPUT | K_INTEGER)) {
        fmi2Status st = fresh_outputs(c, vr, nvr, "fmi2GetInteger");
        if (st != fmi2OK) return st;
        const double *v = c->values;
        for (size_t i = 0; i < nvr; i++) {
            double x = v[c->slot[vr[i]]];
            if (!(x >= -2147483648.0 && x <= 2147483647.0)) /* never written so */
                return get_values(c, "fmi2GetInteger", T_INTEGER, vr, nvr, value);
        }
        for (size_t i = 0; i < nvr; i++) value[i] = (fmi2Integer)v[c->slot[vr[i]]];
        return fmi2OK;
    }
    return get_values(c, "fmi2GetInteger", T_INTEGER, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 fmi2Boolean value[]) {
    return get_values((Comp *)c, "fmi2GetBoolean", T_BOOLEAN, vr, nvr, value);
}
EXPORT fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                fmi2String value[]) {
    return get_values((Comp *)c, "fmi2GetString", T_STRING, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                              const fmi2Real value[]) {
    Comp *c = (Comp *)comp;
    /* inputs during the steps: into the buffer (a non-finite value is refused by the
     * step, naming the input, as when Python stores it) */
    if (is_live(c) && value != NULL && all_in_buffer(c, vr, nvr, K_INPUT | K_FEEDS)) {
        double *v = c->values;
        for (size_t i = 0; i < nvr; i++) {
            v[c->slot[vr[i]]] = value[i];
            if (c->kind[vr[i]] & K_FEEDS) c->stale = 1;
        }
        if (nvr > 0) v[0] += 1.0;
        return fmi2OK;
    }
    return set_values(c, "fmi2SetReal", T_REAL, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Integer value[]) {
    return set_values((Comp *)c, "fmi2SetInteger", T_INTEGER, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                 const fmi2Boolean value[]) {
    return set_values((Comp *)c, "fmi2SetBoolean", T_BOOLEAN, vr, nvr, value);
}
EXPORT fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                const fmi2String value[]) {
    return set_values((Comp *)c, "fmi2SetString", T_STRING, vr, nvr, value);
}

/* ---- FMU state ---------------------------------------------------------- */
#define STATE_STATES (ST_INSTANTIATED | ST_INIT | ST_STEP | ST_TERMINATED | ST_ERROR)

static int known_state(Comp *c, const char *function, fmi2FMUstate state, double *time) {
    if (state_find(state, time, 0)) return 1;
    log_fmt(c, fmi2Error, "%s: state %p is not one this FMU returned (or it was freed)",
            function, state);
    return 0;
}

EXPORT fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2GetFMUstate", STATE_STATES)) return fmi2Error;
    if (state == NULL) {
        log_fmt(c, fmi2Error, "fmi2GetFMUstate: null pointer for the state");
        return fmi2Error;
    }
    /* a non-null *state is a state to reuse: it must be ours */
    if (*state != NULL && !known_state(c, "fmi2GetFMUstate", *state, NULL)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *r = PyObject_CallMethod(c->inst, "_get_fmu_state", NULL);
    fmi2Status st = finish(c, r, "fmi2GetFMUstate");
    if (st == fmi2OK && !state_add(c, r, c->last_time)) {
        log_fmt(c, fmi2Error, "fmi2GetFMUstate: out of memory");
        Py_DECREF(r);
        st = fmi2Error;
    } else if (st == fmi2OK) {
        if (*state != NULL && state_find(*state, NULL, 1)) Py_DECREF((PyObject *)*state);
        *state = r;
    }
    PyGILState_Release(gil);
    return st;
}

EXPORT fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate state) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SetFMUstate", STATE_STATES)) return fmi2Error;
    if (state == NULL) {
        log_fmt(c, fmi2Error, "fmi2SetFMUstate: null state");
        return fmi2Error;
    }
    double time = NAN;
    if (!known_state(c, "fmi2SetFMUstate", state, &time)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *r = PyObject_CallMethod(c->inst, "_set_fmu_state", "O", (PyObject *)state);
    fmi2Status st = finish(c, r, "fmi2SetFMUstate");
    Py_XDECREF(r);
    PyGILState_Release(gil);
    if (st == fmi2OK) {
        c->last_time = time; /* where the next step must start */
        if (c->state == ST_INSTANTIATED) c->restored_time = time; /* see SetupExperiment */
        c->stale = 0;        /* the slave published the restored outputs */
        drop_kernel(c);      /* the restore rebuilt the slave's arrays: ask again */
    }
    return st;
}

EXPORT fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *state) {
    Comp *c = (Comp *)comp;
    if (c == NULL || !is_live(c) || state == NULL) return fmi2Error;
    if (*state == NULL) return fmi2OK;
    if (!state_find(*state, NULL, 1)) { /* freed twice, or never ours */
        log_fmt(c, fmi2Error, "fmi2FreeFMUstate: state %p is not one this FMU returned "
                              "(or it was freed already)", *state);
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    Py_DECREF((PyObject *)*state);
    PyGILState_Release(gil);
    *state = NULL;
    return fmi2OK;
}

/* A serialized state is STATE_MAGIC, the communication time it was taken at (a
 * double, this machine's byte order: linux64 only), then the slave's bytes; so a
 * deserialized state restores the FMU to its time, and the step-continuity check of
 * fmi2DoStep holds after it. */
static const char STATE_MAGIC[8] = {'M', 'S', 'W', 'S', 'T', 'A', 'T', '1'};
#define STATE_HEADER (sizeof STATE_MAGIC + sizeof(double))

static PyObject *state_bytes(Comp *c, fmi2FMUstate state, const char *function) {
    PyObject *r = PyObject_CallMethod(c->cls, "_fmu_state_to_bytes", "O", (PyObject *)state);
    if (r != NULL && PyBytes_Size(r) < 0) { /* TypeError: not bytes */
        Py_DECREF(r);
        r = NULL;
    }
    if (finish(c, r, function) != fmi2OK) return NULL;
    return r;
}

EXPORT fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate state,
                                             size_t *size) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SerializedFMUstateSize", STATE_STATES)) return fmi2Error;
    if (state == NULL || size == NULL) return fmi2Error;
    if (!known_state(c, "fmi2SerializedFMUstateSize", state, NULL)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *b = state_bytes(c, state, "fmi2SerializedFMUstateSize");
    if (b != NULL) *size = STATE_HEADER + (size_t)PyBytes_Size(b);
    Py_XDECREF(b);
    PyGILState_Release(gil);
    return b != NULL ? fmi2OK : fmi2Error;
}

EXPORT fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate state,
                                        fmi2Byte serializedState[], size_t size) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SerializeFMUstate", STATE_STATES)) return fmi2Error;
    if (state == NULL || serializedState == NULL) return fmi2Error;
    double time = NAN;
    if (!known_state(c, "fmi2SerializeFMUstate", state, &time)) return fmi2Error;
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *b = state_bytes(c, state, "fmi2SerializeFMUstate");
    fmi2Status st = fmi2Error;
    if (b != NULL) {
        size_t need = STATE_HEADER + (size_t)PyBytes_Size(b);
        if (need != size) {
            log_fmt(c, fmi2Error, "fmi2SerializeFMUstate: buffer of %zu bytes, state needs %zu",
                    size, need);
        } else {
            memcpy(serializedState, STATE_MAGIC, sizeof STATE_MAGIC);
            memcpy(serializedState + sizeof STATE_MAGIC, &time, sizeof time);
            memcpy(serializedState + STATE_HEADER, PyBytes_AsString(b), size - STATE_HEADER);
            st = fmi2OK;
        }
    }
    Py_XDECREF(b);
    PyGILState_Release(gil);
    return st;
}

EXPORT fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                          size_t size, fmi2FMUstate *state) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2DeSerializeFMUstate", STATE_STATES)) return fmi2Error;
    if (serializedState == NULL || state == NULL) return fmi2Error;
    if (*state != NULL && !known_state(c, "fmi2DeSerializeFMUstate", *state, NULL))
        return fmi2Error;
    if (size > (size_t)SSIZE_MAX) {
        log_fmt(c, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes: too many", size);
        return fmi2Error;
    }
    double time = NAN;
    if (size >= STATE_HEADER) memcpy(&time, serializedState + sizeof STATE_MAGIC, sizeof time);
    if (size < STATE_HEADER || memcmp(serializedState, STATE_MAGIC, sizeof STATE_MAGIC) != 0 ||
        !isfinite(time)) {
        log_fmt(c, fmi2Error, "fmi2DeSerializeFMUstate: %zu bytes that are not a state this "
                              "FMU serialized (no mastsway state header with a finite time)",
                size);
        return fmi2Error;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    PyObject *b = PyBytes_FromStringAndSize(serializedState + STATE_HEADER,
                                            (Py_ssize_t)(size - STATE_HEADER));
    PyObject *r = b ? PyObject_CallMethod(c->cls, "_fmu_state_from_bytes", "O", b) : NULL;
    Py_XDECREF(b);
    fmi2Status st = finish(c, r, "fmi2DeSerializeFMUstate");
    if (st == fmi2OK && !state_add(c, r, time)) {
        log_fmt(c, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        Py_DECREF(r);
        st = fmi2Error;
    } else if (st == fmi2OK) {
        if (*state != NULL && state_find(*state, NULL, 1)) Py_DECREF((PyObject *)*state);
        *state = r;
    }
    PyGILState_Release(gil);
    return st;
}

/* ---- native steps (native_model.h): what the runtime offers a model ------- */

/* Whether `slot` is the value-buffer slot of a variable with one of the `kinds` bits
 * (a kernel's slots must be those of its inputs and outputs). */
int mastsway_slot_has(const Comp *c, long slot, int kinds) {
    if (slot < 0) return 0;
    for (size_t vr = 0; vr < c->n_table; vr++)
        if (c->slot[vr] == slot) /* an Integer output's slot only where one is asked for */
            return (c->kind[vr] & kinds & ~K_INTEGER) != 0 &&
                   (c->kind[vr] & K_INTEGER) == (kinds & K_INTEGER);
    return 0;
}

/* h to 10 significant digits, correctly rounded: the value of
 * mastsway_fmi.resolved_step, whose map the slaves' kernels are built for. */
double mastsway_resolved_step(double h) {
    char text[40];
    snprintf(text, sizeof text, "%.10g", h);
    return strtod(text, NULL);
}

/* The one reader of a kernel answer (native_model.h). */
int mastsway_parse_kernel(const Comp *c, const MastswayAnswer *answer, size_t first,
                          size_t n_addresses, void **addresses, size_t n_slots, int32_t *slots,
                          int kinds) {
    if (answer == NULL || first > answer->n || n_addresses + n_slots > answer->n - first)
        return 0;
    const intptr_t *item = answer->item + first;
    for (size_t i = 0; i < n_addresses; i++) {
        if (item[i] == 0) return 0;
        addresses[i] = (void *)item[i];
    }
    for (size_t i = 0; i < n_slots; i++) {
        intptr_t slot = item[n_addresses + i];
        /* an input's slot must be an input's, an output's an output's */
        if (!((slot == -1 && (kinds & K_OPTIONAL)) ||
              mastsway_slot_has(c, (long)slot, kinds & ~K_OPTIONAL)))
            return 0;
        slots[i] = (int32_t)slot;
    }
    return 1;
}

void mastsway_native_log(const Comp *c, int status, const char *format, ...) {
    va_list ap;
    va_start(ap, format);
    log_vfmt((Comp *)c, (fmi2Status)status, format, ap);
    va_end(ap);
}

/* ---- co-simulation ------------------------------------------------------ */

/* The kernel's step size: h as asked, and the range of step sizes that resolve to
 * the same 10 digits c (a host computing h from its time points passes 1 ms with a
 * jitter of a few ulps): c - half a unit of the 10th digit below c (a tenth of it
 * below a power of ten, where the digits step down) to c + half a unit, each side
 * narrowed by 1 % to stay clear of the boundaries' rounding. */
static void set_kernel_step(Comp *c, double h) {
    c->kernel_h = h;
    c->kernel_lo = c->kernel_hi = NAN;
    double r = mastsway_resolved_step(h);
    char text[40];
    snprintf(text, sizeof text, "%.9e", r); /* d.ddddddddde[+-]XX */
    const char *e = strchr(text, 'e');
    if (!isfinite(r) || !(r > 0.0) || e == NULL) return;
    long exponent = strtol(e + 1, NULL, 10);
    int power_of_ten = strncmp(text, "1.000000000e", 12) == 0;
    snprintf(text, sizeof text, "5e%ld", exponent - 10);
    double half = strtod(text, NULL); /* half a unit of the 10th digit */
    c->kernel_lo = r - 0.99 * (power_of_ten ? half / 10.0 : half);
    c->kernel_hi = r + 0.99 * half;
}

/* Whether a step of h may use the kernel asked for kernel_h (set_kernel_step). */
static int step_matches(const Comp *c, double h) {
    return h == c->kernel_h || (h >= c->kernel_lo && h <= c->kernel_hi);
}

/* The dispatcher: after a step in Python at a step size h it has not asked about, the
 * slave's answer to the model's method (native_model.h), read into integers, and the
 * model's kernel from it, or none. Asked once per step size, whatever the answer. */
#define MAX_ANSWER 1000000
_Static_assert(sizeof(long) == sizeof(intptr_t), "linux64: a Python int's long holds an address");

static void native_kernel(Comp *c, double h) {
    drop_kernel(c);
    set_kernel_step(c, h); /* asked for h: no second call for it, whatever the answer */
    const MastswayNativeStep *model = native_model();
    if (model == NULL) return; /* every step is Python's */
    PyObject *r = PyObject_HasAttrString(c->inst, model->method)
                      ? PyObject_CallMethod(c->inst, model->method, "d", h)
                      : NULL;
    PyObject *seq = r ? PySequence_List(r) : NULL;
    Py_ssize_t n = seq ? PyList_Size(seq) : -1;
    intptr_t *item = n > 0 && n <= MAX_ANSWER ? malloc((size_t)n * sizeof *item) : NULL;
    int ok = item != NULL; /* [] declines */
    for (Py_ssize_t i = 0; ok && i < n; i++) {
        item[i] = (intptr_t)PyLong_AsLong(PyList_GetItem(seq, i));
        ok = !PyErr_Occurred(); /* not an int: declined */
    }
    if (ok) {
        MastswayAnswer answer = {item, (size_t)n};
        c->kernel = model->kernel(c, &answer, h);
    }
    free(item);
    Py_XDECREF(seq);
    Py_XDECREF(r);
    PyErr_Clear();
}

EXPORT fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                             fmi2Real communicationStepSize,
                             fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2DoStep", ST_STEP)) return fmi2Error;
    if (!isfinite(currentCommunicationPoint) || !isfinite(communicationStepSize) ||
        !(communicationStepSize > 0.0)) {
        log_fmt(c, fmi2Error, "fmi2DoStep: communication step size = %.17g s at t = %.17g s: "
                              "must be finite and > 0",
                communicationStepSize, currentCommunicationPoint);
        c->state = ST_ERROR;
        return fmi2Error;
    }
    /* Steps follow on: t_{k+1} = t_k + h (or where fmi2SetFMUstate put the FMU: every
     * state carries its time). A master computing t0 + k h differs from our running
     * sum by rounding only. */
    if (!same_time(currentCommunicationPoint, c->last_time)) {
        log_fmt(c, fmi2Error, "fmi2DoStep: communication point %.17g s, but the FMU is at "
                              "%.17g s: steps must follow on (or restore a state first)",
                currentCommunicationPoint, c->last_time);
        return fmi2Error;
    }
    int matches = step_matches(c, communicationStepSize);
    if (matches && c->kernel != NULL &&
        native_model()->step(c->kernel, c->values, currentCommunicationPoint,
                             communicationStepSize)) {
        c->last_time = currentCommunicationPoint + communicationStepSize;
        c->stale = 0;      /* every output the native step computes is written ... */
        c->lazy_stale = 1; /* ... the others are published when read */
        return fmi2OK;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    /* with a value buffer, the step also publishes the outputs in it */
    PyObject *name = py_name(c->values != NULL ? N_STEP_AND_PUBLISH : N_DO_STEP);
    PyObject *t = PyFloat_FromDouble(currentCommunicationPoint);
    PyObject *h = PyFloat_FromDouble(communicationStepSize);
    PyObject *r = (name && t && h) ? PyObject_CallMethodObjArgs(c->inst, name, t, h, NULL) : NULL;
    Py_XDECREF(t);
    Py_XDECREF(h);
    fmi2Status st = finish(c, r, "fmi2DoStep");
    if (st == fmi2OK) {
        int done = PyObject_IsTrue(r);
        if (done == 1) {
            c->last_time = currentCommunicationPoint + communicationStepSize;
            c->stale = 0;
            c->lazy_stale = 0;
            if (c->values != NULL && !matches) native_kernel(c, communicationStepSize);
        } else {
            PyErr_Clear();
            log_fmt(c, fmi2Discard, "fmi2DoStep: the slave could not complete the step");
            st = fmi2Discard;
        }
    }
    Py_XDECREF(r);
    PyGILState_Release(gil);
    return st;
}

EXPORT fmi2Status fmi2CancelStep(fmi2Component comp) {
    log_fmt((Comp *)comp, fmi2Error, "fmi2CancelStep: steps are never asynchronous here");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    log_fmt((Comp *)comp, fmi2Discard, "fmi2GetStatus: no asynchronous step to report");
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Comp *c = (Comp *)comp;
    if (c == NULL || !is_live(c) || value == NULL) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = c->last_time;
        return fmi2OK;
    }
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s,
                                       fmi2Integer *value) {
    (void)comp;
    (void)s;
    (void)value;
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                       fmi2Boolean *value) {
    if (comp == NULL || !is_live(comp) || value == NULL) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = 0;
        return fmi2OK;
    }
    return fmi2Discard;
}

EXPORT fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s,
                                      fmi2String *value) {
    (void)comp;
    (void)s;
    (void)value;
    return fmi2Discard;
}

EXPORT fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                              size_t nvr, const fmi2Integer order[],
                                              const fmi2Real value[]) {
    Comp *c = (Comp *)comp;
    if (!allowed(c, "fmi2SetRealInputDerivatives", ST_INIT | ST_STEP)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (vr == NULL || order == NULL || value == NULL) {
        log_fmt(c, fmi2Error, "fmi2SetRealInputDerivatives: null array");
        return fmi2Error;
    }
    if (c->state == ST_STEP && c->n_rates > 0) {
        /* The per-step path: first derivatives of ramped inputs, finite, stored in
         * the slave's rate array. Anything else (an unknown reference, another
         * order, a NaN) goes to the slave, which stores the same values up to the
         * bad one and names it, so both paths leave the same state. */
        size_t i = 0;
        for (; i < nvr; i++) {
            size_t k = 0;
            while (k < c->n_rates && c->rate_vr[k] != vr[i]) k++;
            if (k == c->n_rates || order[i] != 1 || !isfinite(value[i])) break;
            c->rates[k] = value[i];
        }
        if (i == nvr) return fmi2OK;
    }
    PyGILState_STATE gil = PyGILState_Ensure();
    fmi2Status st;
    if (!PyObject_HasAttrString(c->inst, "set_real_input_derivatives")) {
        log_fmt(c, fmi2Error, "fmi2SetRealInputDerivatives: not supported by this FMU "
                              "(canInterpolateInputs = false)");
        st = fmi2Error;
    } else {
        PyObject *refs = vr_list(vr, nvr);
        PyObject *orders = PyList_New((Py_ssize_t)nvr);
        PyObject *values = PyList_New((Py_ssize_t)nvr);
        for (size_t i = 0; orders && values && i < nvr; i++) {
            PyList_SetItem(orders, (Py_ssize_t)i, PyLong_FromLong(order[i]));
            PyList_SetItem(values, (Py_ssize_t)i, PyFloat_FromDouble(value[i]));
        }
        PyObject *r = (refs && orders && values)
                          ? PyObject_CallMethod(c->inst, "set_real_input_derivatives", "OOO",
                                                refs, orders, values)
                          : NULL;
        Py_XDECREF(refs);
        Py_XDECREF(orders);
        Py_XDECREF(values);
        st = finish(c, r, "fmi2SetRealInputDerivatives");
        Py_XDECREF(r);
    }
    PyGILState_Release(gil);
    return st;
}

EXPORT fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp,
                                               const fmi2ValueReference vr[], size_t nvr,
                                               const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    log_fmt((Comp *)comp, fmi2Error, "fmi2GetRealOutputDerivatives: not supported "
                                     "(maxOutputDerivativeOrder = 0)");
    return fmi2Error;
}

EXPORT fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp,
                                               const fmi2ValueReference vUnknown_ref[],
                                               size_t nUnknown,
                                               const fmi2ValueReference vKnown_ref[],
                                               size_t nKnown, const fmi2Real dvKnown[],
                                               fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    log_fmt((Comp *)comp, fmi2Error, "fmi2GetDirectionalDerivative: not supported "
                                     "(providesDirectionalDerivative = false)");
    return fmi2Error;
}
