/*
 * The Dashpot's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_dashpot.Dashpot.do_step and _output_vector and of
 * mastsway.dashpot.Dashpot.command and lag_step, the same operations in the same
 * order (README.md here, "Native step").
 *
 * The slave's `_lag_kernel(h)` answers [address of P = [gain, limit, tau, h,
 * exp(-h / tau), T, Phi_00, Phi_01, Phi_10, Phi_11, Gamma_0, Gamma_1,
 * impulse_reference], address of its drive force (1), address of its input rates (3),
 * slots of tractor_velocity, tip_velocity, tractor_control_force, force_command,
 * addresses of the owed impulse D (1), its integral (1) and the commanded impulse J
 * (1), slot of deflection], or [] while a trace is written. The force, the rates, D,
 * its integral and J are the slave's for the instance's life, P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    const double *P;
    double *force, *rates, *owed, *owed_integral, *delivered;
    /* tractor_velocity, tip_velocity, tractor_control_force, force_command, deflection */
    int32_t slot[5];
} Lag;

static void *lag_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[6];
    Lag *k = answer->n == 11 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 2, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 5, 0, NULL, 2, k->slot + 2, K_ANY_OUTPUT) &&
             mastsway_parse_kernel(fmu, answer, 7, 3, address + 3, 1, k->slot + 4, K_ANY_INPUT);
    /* the parameters are for this step size */
    ok = ok && ((const double *)address[0])[3] == mastsway_resolved_step(h);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = address[0];
    k->force = address[1];
    k->rates = address[2];
    k->owed = address[3];
    k->owed_integral = address[4];
    k->delivered = address[5];
    return k;
}

/* The demand of mastsway.dashpot.Dashpot.demand: g (b - a) + (2/T) D + (1/T^2) I
 * (the owed terms only where D or I is not 0). */
static double lag_demand(const double *P, double a, double b, double D, double I) {
    double raw = P[0] * (b - a);
    if (D != 0.0 || I != 0.0) raw = raw + ((2.0 / P[5]) * D + (1.0 / (P[5] * P[5])) * I);
    return raw;
}

/* The owed impulse D of the slave's _owed_now: g y - J with the deflection as
 * reference (P[12] = 1), else the state. */
static double lag_owed(const Lag *k, const double *v) {
    return k->P[12] != 0.0 ? k->P[0] * v[k->slot[4]] - *k->delivered : *k->owed;
}

/* The command of the slave's _demand_and_command, and 0 where it is not finite:
 * min(max(raw, -F), F) with Python's min and max. */
static double lag_command(const double *P, double raw) {
    double x = -P[1] > raw ? -P[1] : raw;
    x = P[1] < x ? P[1] : x;
    return isfinite(x) ? x : 0.0;
}

/* The saturated command at the step's start and end (the ramped inputs advanced as
 * advance_ramped_inputs advances them, each set counted), the exact lag
 * F' = c0 + c1 (h - tau) + (F - c0 + c1 tau) e^(-h/tau) clipped to +-F_max, and the
 * withheld impulse (D, I) after the step, the excess held at its mean.
 * Returns 0 without changing anything when an input or the force is not finite. */
static int lag_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is P[3] */
    Lag *k = kernel;
    const double *P = k->P;
    double h = P[3], tau = P[2];
    double a = v[k->slot[0]], b = v[k->slot[1]], y = v[k->slot[4]];
    if (!isfinite(a + b + y)) return 0;
    double D = lag_owed(k, v), I = *k->owed_integral;
    double raw_start = lag_demand(P, a, b, D, I), raw_end = raw_start;
    double start = lag_command(P, raw_start), end = start;
    double r0 = k->rates[0], r1 = k->rates[1], r2 = k->rates[2];
    int ramped = r0 != 0.0 || r1 != 0.0 || r2 != 0.0;
    if (ramped) { /* the inputs at the step's end (advance_ramped_inputs) */
        a = a + r0 * h;
        b = b + r1 * h;
        y = y + r2 * h;
        /* the owed impulse at the end with the inputs there, J as at the start */
        double D_end = P[12] != 0.0 ? P[0] * y - *k->delivered : D;
        raw_end = lag_demand(P, a, b, D_end, I);
        end = lag_command(P, raw_end);
    }
    double force = end;
    if (tau != 0.0) {
        double rate = (end - start) / h;
        double value = start + rate * (h - tau) + (*k->force - start + rate * tau) * P[4];
        double x = -P[1] > value ? -P[1] : value;
        force = P[1] < x ? P[1] : x;
    }
    double D1, I1, J1 = 0.0;
    if (P[12] != 0.0) { /* D = g y - J, J the impulse commanded */
        J1 = *k->delivered + h * (0.5 * (start + end));
        D1 = P[0] * y - J1;
        I1 = I + h * (0.5 * (D + D1));
    } else { /* what the limit withheld over the step (Dashpot.owed_step) */
        double excess = 0.5 * ((raw_start - start) + (raw_end - end));
        D1 = P[6] * D + P[7] * I + P[10] * excess;
        I1 = P[8] * D + P[9] * I + P[11] * excess;
    }
    if (!isfinite(force + D1 + I1 + J1)) return 0;
    if (ramped) { /* each input set once, as the slave's properties count it */
        v[k->slot[0]] = a;
        v[0] += 1.0;
        v[k->slot[1]] = b;
        v[0] += 1.0;
        v[k->slot[4]] = y;
        v[0] += 1.0;
        k->rates[0] = k->rates[1] = k->rates[2] = 0.0;
    }
    *k->force = force;
    *k->owed = D1;
    *k->owed_integral = I1;
    *k->delivered = J1;
    /* the outputs read at the step's end: the command with the owed impulse there
     * (the slave's getters; end itself while nothing is owed) */
    double command = lag_command(P, lag_demand(P, a, b, D1, I1));
    v[k->slot[2]] = tau == 0.0 ? command : force;
    v[k->slot[3]] = command;
    return 1;
}

/* The outputs for the inputs as they are now (Dashpot._output_vector: the command,
 * and the force the lag holds or, with no lag, the command), so that a host setting
 * the inputs and then reading the outputs before the step calls no Python. */
static void lag_publish(void *kernel, double *v) {
    Lag *k = kernel;
    double raw = lag_demand(k->P, v[k->slot[0]], v[k->slot[1]], lag_owed(k, v), *k->owed_integral);
    double command = lag_command(k->P, raw);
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
