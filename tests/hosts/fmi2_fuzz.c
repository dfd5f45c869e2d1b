/* Random FMI 2.0 call sequences against the runtime (fmu_src/fmi_runtime), for
 * tests/test_runtime_fuzz.py: built into one executable with the runtime's sources
 * and AddressSanitizer and UndefinedBehaviorSanitizer, so that any memory error or
 * undefined behaviour in the runtime aborts with a report.
 *
 *   fmi2_fuzz RESOURCE_URI GUID N_SEQUENCES SEED N_VARIABLES
 *
 * Each sequence instantiates (sometimes with a wrong GUID, type or location), makes
 * 3 to 30 calls chosen at random with random arguments (valid and invalid value
 * references, NaN, infinities, steps that jump, states that are bogus, freed twice
 * or deserialized from garbage, calls out of order, on a freed or a bogus instance),
 * then frees the instance (sometimes twice). Every status must be one of FMI's
 * (fmi2OK .. fmi2Pending); prints the counts and exits 0. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Comp;
typedef void *State;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t);
    void (*release)(void *);
    void *step_finished, *environment;
} Callbacks;

Comp fmi2Instantiate(const char *, int, const char *, const char *, const Callbacks *, int, int);
void fmi2FreeInstance(Comp);
int fmi2SetupExperiment(Comp, int, double, double, int, double);
int fmi2EnterInitializationMode(Comp);
int fmi2ExitInitializationMode(Comp);
int fmi2Terminate(Comp);
int fmi2Reset(Comp);
int fmi2GetReal(Comp, const unsigned *, size_t, double *);
int fmi2SetReal(Comp, const unsigned *, size_t, const double *);
int fmi2GetInteger(Comp, const unsigned *, size_t, int *);
int fmi2SetInteger(Comp, const unsigned *, size_t, const int *);
int fmi2GetString(Comp, const unsigned *, size_t, const char **);
int fmi2SetString(Comp, const unsigned *, size_t, const char *const *);
int fmi2SetRealInputDerivatives(Comp, const unsigned *, size_t, const int *, const double *);
int fmi2DoStep(Comp, double, double, int);
int fmi2GetFMUstate(Comp, State *);
int fmi2SetFMUstate(Comp, State);
int fmi2FreeFMUstate(Comp, State *);
int fmi2SerializedFMUstateSize(Comp, State, size_t *);
int fmi2SerializeFMUstate(Comp, State, char *, size_t);
int fmi2DeSerializeFMUstate(Comp, const char *, size_t, State *);

static uint64_t rng = 88172645463325252ULL;
static uint64_t next(void) {
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return rng;
}
static int below(int n) { return (int)(next() % (uint64_t)n); }

static long messages = 0;
static void logger(void *env, const char *name, int status, const char *category,
                   const char *format, ...) {
    (void)env, (void)name, (void)status, (void)category, (void)format;
    messages++;
}
static void *allocate(size_t n, size_t size) { return calloc(n, size); }

static long statuses[8];
static void seen(int status) {
    if (status < 0 || status > 5) {
        fprintf(stderr, "status %d is not an fmi2Status\n", status);
        exit(3);
    }
    statuses[status]++;
}

static double number(void) {
    switch (below(8)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return 1e300;
    case 4: return -1e-300;
    case 5: return 0.0;
    default: return (double)(next() % 2001) / 1000.0 - 1.0;
    }
}

int main(int argc, char **argv) {
    if (argc != 6) return 2;
    const char *uri = argv[1], *guid = argv[2];
    long sequences = atol(argv[3]);
    rng ^= (uint64_t)atol(argv[4]) * 2654435761ULL;
    int n_vars = atoi(argv[5]);
    Callbacks cb = {logger, allocate, free, NULL, NULL};
    static char bogus_bytes[64];
    Comp bogus_comp = (Comp)bogus_bytes;
    for (long s = 0; s < sequences; s++) {
        int kind = below(20);
        Comp c = fmi2Instantiate("fuzz", kind == 0 ? 0 : 1, kind == 1 ? "not-the-guid" : guid,
                                 kind == 2 ? "file:///nonexistent/resources" : uri, &cb, 0,
                                 below(2));
        State states[4] = {NULL, NULL, NULL, NULL};
        State freed = NULL;
        double t = 0.0, h = 1e-3;
        int calls = 3 + below(28);
        for (int k = 0; k < calls; k++) {
            Comp target = below(40) == 0 ? bogus_comp : c;
            unsigned vr[4];
            double values[4];
            int ints[4], orders[4];
            size_t n = (size_t)below(5);
            for (size_t i = 0; i < 4; i++) {
                vr[i] = (unsigned)below(n_vars + 6) - (below(30) == 0 ? 1000u : 0u);
                values[i] = number();
                ints[i] = below(6) - 1;
                orders[i] = below(4) - 1;
            }
            State *slot = &states[below(4)];
            switch (below(22)) {
            case 0: seen(fmi2SetupExperiment(target, below(2), 1e-6, below(8) ? 0.0 : number(),
                                             below(2), 10.0)); t = 0.0; break;
            case 1: seen(fmi2EnterInitializationMode(target)); break;
            case 2: seen(fmi2ExitInitializationMode(target)); break;
            case 3: seen(fmi2SetReal(target, vr, n, values)); break;
            case 4: seen(fmi2GetReal(target, vr, n, values)); break;
            case 5: seen(fmi2SetInteger(target, vr, n, ints)); break;
            case 6: seen(fmi2GetInteger(target, vr, n, ints)); break;
            case 7: seen(fmi2SetRealInputDerivatives(target, vr, n, orders, values)); break;
            case 8: case 9: case 10: {
                double at = below(6) ? t : (below(2) ? t + 5.0 : t - 1.0);
                double step = below(10) ? h : number();
                int st = fmi2DoStep(target, at, step, 0);
                seen(st);
                if (st == 0) t = at + step;
                break;
            }
            case 11: seen(fmi2GetFMUstate(target, slot)); break;
            case 12: seen(fmi2SetFMUstate(target, *slot)); break;
            case 13: {
                State before = *slot;
                int st = fmi2FreeFMUstate(target, slot);
                seen(st);
                if (st == 0 && before != NULL) freed = before;
                break;
            }
            case 14: { /* a bogus state, or one freed already */
                State bad = below(2) ? (State)(uintptr_t)0x1234 : freed;
                State copy = bad;
                switch (below(4)) {
                case 0: seen(fmi2SetFMUstate(target, bad)); break;
                case 1: seen(fmi2FreeFMUstate(target, &copy)); break;
                case 2: seen(fmi2GetFMUstate(target, &copy)); /* writes a new state */
                    if (copy != bad) seen(fmi2FreeFMUstate(target, &copy)); break;
                default: { size_t size = 0; seen(fmi2SerializedFMUstateSize(target, bad, &size)); }
                }
                break;
            }
            case 15: {
                size_t size = 0;
                int st = fmi2SerializedFMUstateSize(target, *slot, &size);
                seen(st);
                if (st == 0 && size < (1u << 24)) {
                    char *bytes = malloc(size ? size : 1);
                    seen(fmi2SerializeFMUstate(target, *slot, bytes, size));
                    if (size && below(2)) bytes[below((int)size)] ^= (char)(1 + below(255));
                    State other = NULL;
                    int d = fmi2DeSerializeFMUstate(target, bytes, size, &other);
                    seen(d);
                    if (d == 0) seen(fmi2FreeFMUstate(target, &other));
                    free(bytes);
                }
                break;
            }
            case 16: { /* garbage bytes */
                char bytes[32];
                for (int i = 0; i < 32; i++) bytes[i] = (char)next();
                State other = NULL;
                int d = fmi2DeSerializeFMUstate(target, bytes, (size_t)below(33), &other);
                seen(d);
                if (d == 0) seen(fmi2FreeFMUstate(target, &other));
                break;
            }
            case 17: {
                const char *text[4] = {"", "x", "0,1;1,0", "\xff\xfe"};
                seen(fmi2SetString(target, vr, n, text));
                break;
            }
            case 18: {
                const char *out[4];
                seen(fmi2GetString(target, vr, n, out));
                break;
            }
            case 19: seen(fmi2Terminate(target)); break;
            case 20: seen(fmi2Reset(target)); t = 0.0; break;
            default: seen(fmi2GetReal(target, NULL, 0, NULL)); break;
            }
        }
        for (int i = 0; i < 4; i++)
            if (states[i] != NULL && below(3)) seen(fmi2FreeFMUstate(c, &states[i]));
        fmi2FreeInstance(c); /* the rest of its states go with it */
        if (below(4) == 0) fmi2FreeInstance(c);
    }
    printf("sequences %ld messages %ld statuses", sequences, messages);
    for (int i = 0; i < 6; i++) printf(" %ld", statuses[i]);
    printf("\n");
    return 0;
}
