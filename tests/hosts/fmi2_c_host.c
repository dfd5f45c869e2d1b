/* A minimal FMI 2.0 co-simulation host in C, for tests: no Python in the
 * process until the FMU starts it. Usage:
 *   fmi2_c_host BINARY RESOURCE_URI N_STEPS STEP INPUT_VR INPUT_VALUE OUTPUT_VR [GUID [every]]
 * Prints "output <value>" after N_STEPS steps, and every log message; with
 * "every", also "step <k> <value>" after each step k = 1..N_STEPS; then,
 * after freeing the instance, the status of a step and a get on the freed
 * pointer ("after free <status> <status>") and frees it again. */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Comp;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *allocate, *release, *step_finished, *environment;
} Callbacks;

static void logger(void *env, const char *name, int status, const char *category,
                   const char *format, ...) {
    (void)env;
    (void)category;
    va_list ap;
    va_start(ap, format);
    printf("log [%d] %s: ", status, name);
    vprintf(format, ap);
    printf("\n");
    va_end(ap);
}

#define LOAD(var, name)                                   \
    *(void **)(&var) = dlsym(lib, name);                  \
    if (var == NULL) {                                    \
        printf("missing symbol %s\n", name);              \
        return 2;                                         \
    }

int main(int argc, char **argv) {
    if (argc < 8 || argc > 10 || (argc == 10 && strcmp(argv[9], "every") != 0)) return 2;
    const char *guid = argc >= 9 ? argv[8] : "";
    int every = argc == 10;
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        printf("dlopen failed: %s\n", dlerror());
        return 1;
    }
    Comp (*instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    int (*setup)(Comp, int, double, double, int, double);
    int (*enter)(Comp), (*leave)(Comp), (*terminate)(Comp);
    int (*step)(Comp, double, double, int);
    int (*set_real)(Comp, const unsigned *, size_t, const double *);
    int (*get_real)(Comp, const unsigned *, size_t, double *);
    void (*free_instance)(Comp);
    LOAD(instantiate, "fmi2Instantiate");
    LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode");
    LOAD(leave, "fmi2ExitInitializationMode");
    LOAD(terminate, "fmi2Terminate");
    LOAD(step, "fmi2DoStep");
    LOAD(set_real, "fmi2SetReal");
    LOAD(get_real, "fmi2GetReal");
    LOAD(free_instance, "fmi2FreeInstance");
    Callbacks callbacks = {logger, NULL, NULL, NULL, NULL};
    Comp c = instantiate("c_host", 1, guid, argv[2], &callbacks, 0, 0);
    if (c == NULL) {
        printf("instantiate failed\n");
        return 1;
    }
    int n = atoi(argv[3]);
    double h = atof(argv[4]);
    unsigned in_vr = (unsigned)atoi(argv[5]), out_vr = (unsigned)atoi(argv[7]);
    double in_value = atof(argv[6]), out_value = 0.0;
    int status = setup(c, 0, 0.0, 0.0, 0, 0.0);
    if (status == 0) status = enter(c);
    if (status == 0) status = leave(c);
    if (status == 0) status = set_real(c, &in_vr, 1, &in_value);
    for (int k = 0; status == 0 && k < n; k++) {
        status = step(c, k * h, h, 1);
        if (status == 0 && every) {
            status = get_real(c, &out_vr, 1, &out_value);
            printf("step %d %.17g\n", k + 1, out_value);
        }
    }
    if (status == 0) status = get_real(c, &out_vr, 1, &out_value);
    if (status == 0) status = terminate(c);
    free_instance(c);
    double ignored = 0.0;
    int step_after = step(c, 0.0, h, 1);
    int get_after = get_real(c, &out_vr, 1, &ignored);
    printf("after free %d %d\n", step_after, get_after);
    free_instance(c); /* a second free of the same pointer */
    printf("status %d\noutput %.17g\n", status, out_value);
    return status == 0 ? 0 : 1;
}
