/*
 * The Operator's native step for a go-stop (manoeuvre_source = 0; a command table's
 * row search stays Python's): fmu_src/fmi_runtime/native_model.h is the contract.
 * The C of mastsway_operator.Operator.do_step and of
 * mastsway.manoeuvre.Manoeuvre.acceleration_at and velocity_at, the same operations
 * in the same order (README.md here, "Native step").
 *
 * The slave's `_clock_kernel(h)` answers [address of P = [h, resolution,
 * vehicle_mass, acceleration_start, acceleration_end, acceleration, braking_start,
 * braking_end, -deceleration, deceleration], address of its time (1), slots of
 * drive_acceleration, drive_force, reference_velocity], or [] for a command table
 * and while a trace is written. The time is the slave's for the instance's life, P
 * until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    const double *P;
    double *time;
    int32_t slot[3]; /* drive_acceleration, drive_force, reference_velocity */
} Clock;

static void *clock_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[2];
    Clock *k = answer->n == 5 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL && mastsway_parse_kernel(fmu, answer, 0, 2, address, 3, k->slot, K_OUTPUT);
    ok = ok && ((const double *)address[0])[0] == h; /* the parameters are for this h */
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = address[0];
    k->time = address[1];
    return k;
}

/* The time moved to t + h and the outputs there: drive_acceleration (the phase that
 * contains t + the resolution), drive_force = vehicle_mass drive_acceleration and
 * reference_velocity (the four ramps of Manoeuvre.velocity_at, in their order). */
static int clock_step(void *kernel, double *v, double t0, double h) {
    Clock *k = kernel;
    const double *P = k->P;
    double t = t0 + h;
    *k->time = t;
    /* a switch within the resolution, 1e-9 of max(1 s, |t|), counts as reached
     * (mastsway.manoeuvre.time_slack, the same operations) */
    double tr = t + P[1] * fmax(1.0, fabs(t));
    double acc = (P[3] <= tr && tr < P[4]) ? P[5] : (P[6] <= tr && tr < P[7]) ? P[8] : 0.0;
    double s1 = t - P[3], s2 = t - P[4], s3 = t - P[6], s4 = t - P[7];
    double a = P[5], d = P[9];
    v[k->slot[0]] = acc;
    v[k->slot[1]] = P[2] * acc;
    v[k->slot[2]] = 0.0 + a * (s1 > 0.0 ? s1 : 0.0) + -a * (s2 > 0.0 ? s2 : 0.0) +
                    -d * (s3 > 0.0 ? s3 : 0.0) + d * (s4 > 0.0 ? s4 : 0.0);
    return 1; /* no input: nothing to refuse */
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_clock_kernel",
    .kernel = clock_kernel,
    .step = clock_step,
    .publish = NULL, /* no input */
    .drop = free,
};
