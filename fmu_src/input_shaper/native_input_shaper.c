/*
 * The InputShaper's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_input_shaper.InputShaper.do_step and _shaped and of
 * mastsway.shaper.CommandHistory.record and at, the same operations in the same order
 * (README.md here, "Native step").
 *
 * The slave's `_shaper_kernel(h)` answers [address of P = [h, the grid's step size,
 * time resolution, horizon, rows of the history buffer, channels (2), n, A_1 .. A_n,
 * t_1 .. t_n], address of its time (1), address of its command history's buffer
 * (CommandHistory: [f, n, initial (2), rows (time, value (2))], live rows f to
 * f + n - 1), slots of command_acceleration, command_force, shaped_acceleration,
 * shaped_force], or [] while a trace is written. The time and the buffer are the
 * slave's (the buffer until it is full: Python then makes a larger one, so this kernel
 * hands every step back to Python from the one that would overflow it; the kernel
 * method makes room for every row a run at h holds), P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

enum { H, GRID, RESOLUTION, HORIZON, ROWS, CHANNELS, IMPULSES, N_P };
#define MOST_IMPULSES 4096 /* more than any shaper's grid holds (4 per impulse) */
#define WIDTH 3            /* a row: time and the two channels */
#define HEADER 4           /* f, n and the two initial values */

typedef struct {
    const double *P;
    double *time, *history;
    size_t rows, impulses;
    int dead;        /* the history was full, or the grid moves: every step is Python's */
    int32_t slot[4]; /* command_acceleration, command_force, shaped_acceleration, shaped_force */
} Shaper;

static void *shaper_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer,
                           double h) {
    void *address[3];
    Shaper *k = answer->n == 7 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 2, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 5, 0, NULL, 2, k->slot + 2, K_ANY_OUTPUT);
    const double *P = ok ? address[0] : NULL;
    /* the parameters are for this step size and the layout this C knows */
    ok = ok && P[H] == h && P[CHANNELS] == 2.0 && P[IMPULSES] >= 1.0 &&
         P[IMPULSES] <= MOST_IMPULSES && P[ROWS] >= 1.0 && P[ROWS] == floor(P[ROWS]);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->time = address[1];
    k->history = address[2];
    k->rows = (size_t)P[ROWS];
    k->impulses = (size_t)P[IMPULSES];
    k->dead = 0;
    return k;
}

/* mastsway.manoeuvre.time_slack: resolution * max(1 s, |t|) */
static double slack(const double *P, double t) { return P[RESOLUTION] * fmax(1.0, fabs(t)); }

/* Python's math.isclose(a, b, rel_tol, abs_tol=0) */
static int is_close(double a, double b, double rel_tol) {
    if (a == b) return 1;
    if (isinf(a) || isinf(b)) return 0;
    double diff = fabs(b - a);
    return diff <= fabs(rel_tol * b) || diff <= fabs(rel_tol * a) || diff <= 0.0;
}

/* The index in the buffer of row r's time (CommandHistory._row). */
static size_t row(size_t r) { return HEADER + r * WIDTH; }

/* CommandHistory.at: the values in force at `time` (the last row whose time is at or
 * before it, to the slack, by bisect_right's bisection; else the initial values). */
static const double *history_at(const Shaper *k, size_t f, size_t n, double time) {
    const double *b = k->history;
    double reach = time + slack(k->P, time);
    size_t low = 0, high = n;
    while (low < high) {
        size_t middle = (low + high) / 2;
        if (reach < b[row(f + middle)])
            high = middle;
        else
            low = middle + 1;
    }
    return low == 0 ? b + 2 : b + row(f + low - 1) + 1;
}

/* The step from t: the inputs recorded as the command from t + h on
 * (CommandHistory.record), the time moved to t + h and the outputs there,
 * sum_i A_i u(t + h - t_i) per channel in the impulses' order, 0 where not finite
 * (InputShaper._shaped). Returns 0 without changing anything when an input is not
 * finite, the step would move the grid (Python moves it, with its warning) or the
 * history is full. */
static int shaper_step(void *kernel, double *v, double t, double h) {
    Shaper *k = kernel;
    const double *P = k->P;
    if (k->dead) return 0;
    if (!is_close(h, P[GRID], 1e-6)) { /* do_step's test: the impulses move */
        k->dead = 1;
        return 0;
    }
    double u0 = v[k->slot[0]], u1 = v[k->slot[1]];
    if (!(isfinite(u0) && isfinite(u1))) return 0;
    double *b = k->history;
    double fd = b[0], nd = b[1];
    if (!(fd >= 0.0 && nd >= 0.0 && fd + nd <= (double)k->rows)) return 0; /* Python's */
    size_t f = (size_t)fd, n = (size_t)nd;
    double time = t + h;
    /* record(time, (u0, u1)) */
    int same = 0, replace = 0;
    if (n) {
        size_t last = row(f + n - 1);
        same = b[last + 1] == u0 && b[last + 2] == u1;
        double latest = b[last];
        replace = time <= latest + slack(P, latest);
    }
    if (!same) {
        if (!replace) {
            if (f + n == k->rows) { /* at the buffer's end: the live rows to its start */
                if (n == k->rows) { /* full: Python makes a larger buffer, not ours */
                    k->dead = 1;
                    return 0;
                }
                for (size_t j = 0; j < n * WIDTH; j++) b[row(0) + j] = b[row(f) + j];
                f = 0;
            }
            n++;
        }
        size_t r = row(f + n - 1);
        b[r] = time;
        b[r + 1] = u0;
        b[r + 2] = u1;
        /* drop breakpoints no lookup can reach (the last before the horizon kept) */
        double cut = time - P[HORIZON] - 1.0;
        while (n > 1 && b[row(f + 1)] <= cut) {
            b[2] = b[row(f) + 1];
            b[3] = b[row(f) + 2];
            f++;
            n--;
        }
        b[0] = (double)f;
        b[1] = (double)n;
    }
    *k->time = time;
    /* the outputs: sum_i A_i u(time - t_i), in order */
    const double *amplitude = P + N_P, *delay = P + N_P + k->impulses;
    double s0 = 0.0, s1 = 0.0;
    for (size_t i = 0; i < k->impulses; i++) {
        const double *u = history_at(k, f, n, time - delay[i]);
        s0 += amplitude[i] * u[0];
        s1 += amplitude[i] * u[1];
    }
    v[k->slot[2]] = isfinite(s0) ? s0 : 0.0;
    v[k->slot[3]] = isfinite(s1) ? s1 : 0.0;
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_shaper_kernel",
    .kernel = shaper_kernel,
    .step = shaper_step,
    .publish = NULL, /* no output depends on an input directly */
    .drop = free,
};
