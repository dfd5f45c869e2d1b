/* Random FMI 2.0 call sequences against the runtime (fmu_src/fmi_runtime), for
 * tests/test_runtime_fuzz.py: built into one executable with the runtime's sources
 * and AddressSanitizer and UndefinedBehaviorSanitizer, so that any memory error or
 * undefined behaviour in the runtime aborts with a report.
 *
 *   fmi2_fuzz RESOURCE_URI GUID N_SEQUENCES SEED N_VARIABLES
 *
 * Each sequence instantiates (sometimes with a wrong GUID, type or location), half
 * of them go through initialization properly (with, at random, sets, a state taken
 * and set in initialization mode and strings read and set back), then makes 3 to 30
 * calls chosen at random with random arguments (valid and invalid value references,
 * NaN, infinities, steps that jump, states that are bogus, freed twice or
 * deserialized from garbage, calls out of order, on a freed or a bogus instance, a
 * string set from the very pointer a get of it returned, a state set in
 * initialization mode, a deserialized state set and then a step that jumps), then
 * frees the instance (sometimes twice). Every status must be one of FMI's (fmi2OK ..
 * fmi2Pending), and a step that jumps from where a deserialized state put the FMU
 * must be refused; prints the counts and exits 0. */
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
int fmi2GetRealStatus(Comp, int, double *);
#define LAST_SUCCESSFUL_TIME 2 /* fmi2LastSuccessfulTime */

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

/* A get of a string (a random value reference: one that is not a String is refused
 * and ends the sequence's valid calls), then a set with the pointer that get
 * returned (issue 31: the set had freed the kept copy before reading it). */
static void string_round_trip(Comp c, int n_vars) {
    unsigned vr[1] = {(unsigned)below(n_vars)};
    const char *out[1] = {NULL};
    int st = fmi2GetString(c, vr, 1, out);
    seen(st);
    if (st == 0 && below(2)) seen(st = fmi2GetString(c, vr, 1, out)); /* the kept copy */
    if (st == 0) seen(fmi2SetString(c, vr, 1, out));
}

/* Serialize a state of the instance, deserialize and set it, then step from three
 * seconds before where it put the FMU: refused, whatever the state (issue 31: a
 * deserialized state had no time, so any communication point was accepted). */
static void deserialized_then_jump(Comp c) {
    State state = NULL, copy = NULL;
    int st = fmi2GetFMUstate(c, &state);
    seen(st);
    if (st != 0) return;
    size_t size = 0;
    st = fmi2SerializedFMUstateSize(c, state, &size);
    seen(st);
    if (st == 0 && size < (1u << 24)) {
        char *bytes = malloc(size ? size : 1);
        st = fmi2SerializeFMUstate(c, state, bytes, size);
        seen(st);
        if (st == 0) seen(st = fmi2DeSerializeFMUstate(c, bytes, size, &copy));
        free(bytes);
        if (st == 0 && copy != NULL && (st = fmi2SetFMUstate(c, copy)) == 0) {
            double at = NAN;
            seen(fmi2GetRealStatus(c, LAST_SUCCESSFUL_TIME, &at));
            if (!isfinite(at)) {
                fprintf(stderr, "a deserialized state put the FMU at time %g\n", at);
                exit(4);
            }
            if (fmi2DoStep(c, at - 3.0, 0.5, 0) == 0) {
                fprintf(stderr, "a step from %g s was accepted after a deserialized state put "
                                "the FMU at %g s\n", at - 3.0, at);
                exit(4);
            }
            statuses[3]++;
        } else if (copy != NULL) {
            seen(st);
        }
    }
    if (copy != NULL) seen(fmi2FreeFMUstate(c, &copy));
    seen(fmi2FreeFMUstate(c, &state));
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
        if (below(2)) { /* initialization as a host does it, with what issue 31 found */
            seen(fmi2SetupExperiment(c, 0, 0.0, 0.0, 1, 10.0));
            seen(fmi2EnterInitializationMode(c));
            for (int k = below(4); k > 0; k--) {
                unsigned vr[1] = {(unsigned)below(n_vars)};
                double value[1] = {(double)(next() % 2001) / 1000.0 - 1.0};
                switch (below(4)) {
                case 0: seen(fmi2SetReal(c, vr, 1, value)); break;
                case 1: { /* a state taken and set in initialization mode */
                    State early = NULL;
                    seen(fmi2GetFMUstate(c, &early));
                    seen(fmi2SetReal(c, vr, 1, value));
                    seen(fmi2SetFMUstate(c, early));
                    states[0] = early; /* freed with the instance, or set again later */
                    break;
                }
                case 2: string_round_trip(c, n_vars); break;
                default: seen(fmi2GetReal(c, vr, 1, value)); break;
                }
            }
            seen(fmi2ExitInitializationMode(c));
            for (int k = below(3); k > 0; k--) {
                int st = fmi2DoStep(c, t, h, 0);
                seen(st);
                if (st == 0) t += h;
            }
        }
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
            switch (below(25)) {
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
            case 22: string_round_trip(target, n_vars); break;
            case 23: { /* a state set in initialization mode, then the steps */
                State early = NULL;
                seen(fmi2GetFMUstate(target, &early));
                seen(fmi2EnterInitializationMode(target));
                if (early != NULL) seen(fmi2SetFMUstate(target, early));
                seen(fmi2ExitInitializationMode(target));
                double at = NAN;
                if (fmi2GetRealStatus(target, LAST_SUCCESSFUL_TIME, &at) == 0 && isfinite(at)) {
                    int st = fmi2DoStep(target, at, h, 0);
                    seen(st);
                    if (st == 0) t = at + h;
                }
                if (early != NULL) seen(fmi2FreeFMUstate(target, &early));
                break;
            }
            case 24:
                if (target == c) deserialized_then_jump(c);
                break;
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
