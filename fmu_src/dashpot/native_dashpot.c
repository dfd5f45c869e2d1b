/*
 * The Dashpot's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_dashpot.Dashpot.do_step and _output_vector and of
 * mastsway.dashpot.Dashpot.command and lag_step, the same operations in the same
 * order (README.md here, "Native step").
 *
 * The slave's `_lag_kernel(h)` answers [address of P = [gain, limit, tau, h,
 * exp(-h / tau)], address of its drive force (1), address of its input rates (2),
 * slots of tractor_velocity, tip_velocity, tractor_control_force, force_command], or
 * [] while a trace is written. The force and the rates are the slave's for the
 * instance's life, P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    const double *P;
    double *force, *rates;
    int32_t slot[4]; /* tractor_velocity, tip_velocity, tractor_control_force, force_command */
} Lag;

static void *lag_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[3];
    Lag *k = answer->n == 7 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 2, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 5, 0, NULL, 2, k->slot + 2, K_ANY_OUTPUT);
    /* the parameters are for this step size */
    ok = ok && ((const double *)address[0])[3] == mastsway_resolved_step(h);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = address[0];
    k->force = address[1];
    k->rates = address[2];
    return k;
}

/* The command of mastsway.dashpot.Dashpot.command, and 0 where it is not finite
 * (the slave's _command): min(max(g (b - a), -F), F) with Python's min and max. */
static double lag_command(const double *P, double a, double b) {
    double raw = P[0] * (b - a);
    double x = -P[1] > raw ? -P[1] : raw;
    x = P[1] < x ? P[1] : x;
    return isfinite(x) ? x : 0.0;
}

/* The saturated command at the step's start and end (the ramped inputs advanced as
 * advance_ramped_inputs advances them, each set counted) and the exact lag
 * F' = c0 + c1 (h - tau) + (F - c0 + c1 tau) e^(-h/tau) clipped to +-F_max.
 * Returns 0 without changing anything when an input or the force is not finite. */
static int lag_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is P[3] */
    Lag *k = kernel;
    const double *P = k->P;
    double h = P[3], tau = P[2];
    double a = v[k->slot[0]], b = v[k->slot[1]];
    if (!isfinite(a + b)) return 0;
    double start = lag_command(P, a, b), end = start;
    double r0 = k->rates[0], r1 = k->rates[1];
    int ramped = r0 != 0.0 || r1 != 0.0;
    if (ramped) { /* the inputs at the step's end (advance_ramped_inputs) */
        a = a + r0 * h;
        b = b + r1 * h;
        end = lag_command(P, a, b);
    }
    double force = end;
    if (tau != 0.0) {
        double rate = (end - start) / h;
        double value = start + rate * (h - tau) + (*k->force - start + rate * tau) * P[4];
        double x = -P[1] > value ? -P[1] : value;
        force = P[1] < x ? P[1] : x;
    }
    if (!isfinite(force)) return 0;
    if (ramped) { /* each input set once, as the slave's properties count it */
        v[k->slot[0]] = a;
        v[0] += 1.0;
        v[k->slot[1]] = b;
        v[0] += 1.0;
        k->rates[0] = k->rates[1] = 0.0;
    }
    *k->force = force;
    v[k->slot[2]] = tau == 0.0 ? end : force;
    v[k->slot[3]] = end;
    return 1;
}

/* The outputs for the inputs as they are now (Dashpot._output_vector: the command,
 * and the force the lag holds or, with no lag, the command), so that a host setting
 * the inputs and then reading the outputs before the step calls no Python. */
static void lag_publish(void *kernel, double *v) {
    Lag *k = kernel;
    double command = lag_command(k->P, v[k->slot[0]], v[k->slot[1]]);
    v[k->slot[2]] = k->P[2] == 0.0 ? command : *k->force;
    v[k->slot[3]] = command;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_lag_kernel",
    .kernel = lag_kernel,
    .step = lag_step,
    .publish = lag_publish,
    .drop = free,
};
