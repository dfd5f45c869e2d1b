/*
 * The Dashpot's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_dashpot.Dashpot.do_step and _output_vector and of
 * mastsway.dashpot.Dashpot.command, lag_step and return_step, the same operations
 * in the same order (README.md here, "Native step").
 *
 * The slave's `_lag_kernel(h)` answers [address of P = [gain, limit, tau, h,
 * exp(-h / tau), return on (1) or off (0), Phi (16, by rows), G0 (4), G1 (4),
 * deflection reference on (1) or off (0)], address of its drive force (1), address
 * of its input rates (2), address of the impulse return's state z = (S, J, r, r',
 * y_{k-1}, y_{k-1} known) (6), slots of tractor_velocity, tip_velocity,
 * tractor_control_force, force_command, return_force, excess_impulse, deflection],
 * or [] while a trace is written. The force, the rates and z are
 * the slave's for the instance's life, P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

enum {
    P_GAIN, P_LIMIT, P_TAU, P_H, P_DECAY, P_RETURN, P_PHI,
    P_G0 = P_PHI + 16, P_G1 = P_G0 + 4, P_REFERENCE = P_G1 + 4
};

typedef struct {
    const double *P;
    double *force, *rates, *z;
    /* tractor_velocity, tip_velocity, tractor_control_force, force_command,
     * return_force, excess_impulse, deflection */
    int32_t slot[7];
} Lag;

static void *lag_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[4];
    Lag *k = answer->n == 11 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 4, address, 2, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 6, 0, NULL, 4, k->slot + 2, K_ANY_OUTPUT) &&
             mastsway_parse_kernel(fmu, answer, 10, 0, NULL, 1, k->slot + 6, K_ANY_INPUT);
    /* the parameters are for this step size */
    ok = ok && ((const double *)address[0])[P_H] == mastsway_resolved_step(h);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = address[0];
    k->force = address[1];
    k->rates = address[2];
    k->z = address[3];
    return k;
}

/* The command of mastsway.dashpot.Dashpot.command with the return's r, and 0 where
 * it is not finite (the slave's _command): min(max(g (b - a) + r, -F), F) with
 * Python's min and max. */
static double lag_command(const double *P, double a, double b, double r) {
    double raw = P[P_GAIN] * (b - a);
    double v = raw + r;
    double x = -P[P_LIMIT] > v ? -P[P_LIMIT] : v;
    x = P[P_LIMIT] < x ? P[P_LIMIT] : x;
    return isfinite(x) ? x : 0.0;
}

/* mastsway.dashpot.return_step: z' = Phi z + G0 d0 + G1 d1, each row left to right. */
static void return_step(const double *P, const double *z, double d0, double d1, double *out) {
    for (int i = 0; i < 4; i++) {
        const double *row = P + P_PHI + 4 * i;
        double v = row[0] * z[0];
        v = v + row[1] * z[1];
        v = v + row[2] * z[2];
        v = v + row[3] * z[3];
        v = v + P[P_G0 + i] * d0;
        v = v + P[P_G1 + i] * d1;
        out[i] = v;
    }
}

/* The saturated command at the step's start and end (the ramped inputs advanced as
 * advance_ramped_inputs advances them, each set counted), the exact lag
 * F' = c0 + c1 (h - tau) + (F - c0 + c1 tau) e^(-h/tau) clipped to +-F_max, and the
 * impulse return's state. Returns 0 without changing anything when an input, the
 * force or the return's state is not finite. */
static int lag_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is P[P_H] */
    Lag *k = kernel;
    const double *P = k->P;
    double h = P[P_H], tau = P[P_TAU];
    double a0 = v[k->slot[0]], b0 = v[k->slot[1]], y0 = v[k->slot[6]];
    if (!isfinite((a0 + b0) + y0)) return 0;
    double r = k->z[2];
    double start = lag_command(P, a0, b0, r), end = start;
    double a = a0, b = b0, y = y0;
    double r0 = k->rates[0], r1 = k->rates[1], r2 = k->rates[2];
    int ramped = r0 != 0.0 || r1 != 0.0 || r2 != 0.0;
    if (ramped) { /* the inputs at the step's end (advance_ramped_inputs) */
        a = a + r0 * h;
        b = b + r1 * h;
        y = y + r2 * h;
        end = lag_command(P, a, b, r);
    }
    double force = end;
    if (tau != 0.0) {
        double rate = (end - start) / h;
        double value = start + rate * (h - tau) + (*k->force - start + rate * tau) * P[P_DECAY];
        double x = -P[P_LIMIT] > value ? -P[P_LIMIT] : value;
        force = P[P_LIMIT] < x ? P[P_LIMIT] : x;
    }
    if (!isfinite(force)) return 0;
    double z[4];
    int returning = P[P_RETURN] != 0.0, reference = P[P_REFERENCE] != 0.0;
    if (returning) {
        double law0, law1;
        if (reference) /* the deflection's change over the step before */
            law0 = law1 = P[P_GAIN] * (k->z[5] != 0.0 ? y0 - k->z[4] : 0.0) / h;
        else {
            law0 = P[P_GAIN] * (b0 - a0);
            law1 = P[P_GAIN] * (b - a);
        }
        double d0 = start - law0;
        double d1 = end - law1;
        return_step(P, k->z, d0, d1, z);
        /* Python's check: math.isfinite(sum(state)), summed left to right */
        if (!isfinite(((z[0] + z[1]) + z[2]) + z[3])) return 0;
    }
    if (ramped) { /* each input set once, as the slave's properties count it */
        v[k->slot[0]] = a;
        v[0] += 1.0;
        v[k->slot[1]] = b;
        v[0] += 1.0;
        v[k->slot[6]] = y;
        v[0] += 1.0;
        k->rates[0] = k->rates[1] = k->rates[2] = 0.0;
    }
    *k->force = force;
    if (returning) {
        for (int i = 0; i < 4; i++) k->z[i] = z[i];
        if (reference) {
            k->z[4] = y0;
            k->z[5] = 1.0;
        }
    }
    /* the outputs at the step's end: the command with the new r (what the next
     * step starts from, as the slave's _command computes it after the step) */
    double command = returning ? lag_command(P, a, b, k->z[2]) : end;
    v[k->slot[2]] = tau == 0.0 ? command : force;
    v[k->slot[3]] = command;
    v[k->slot[4]] = k->z[2];
    v[k->slot[5]] = k->z[1];
    return 1;
}

/* The outputs for the inputs as they are now (Dashpot._output_vector: the command,
 * and the force the lag holds or, with no lag, the command; the return's r and J),
 * so that a host setting the inputs and then reading the outputs before the step
 * calls no Python. */
static void lag_publish(void *kernel, double *v) {
    Lag *k = kernel;
    double command = lag_command(k->P, v[k->slot[0]], v[k->slot[1]], k->z[2]);
    v[k->slot[2]] = k->P[P_TAU] == 0.0 ? command : *k->force;
    v[k->slot[3]] = command;
    v[k->slot[4]] = k->z[2];
    v[k->slot[5]] = k->z[1];
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_lag_kernel",
    .kernel = lag_kernel,
    .step = lag_step,
    .publish = lag_publish,
    .drop = free,
};
