/*
 * The Accelerometer's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway.sensors.AccelerometerState.step, accelerometer_sample, samples_due
 * and normal_pair, and of PCG64's random_raw (numpy's bit generator), the same
 * operations in the same order (README.md here, "Native step"); the generator and the
 * polar method are ../mastsway_fmi/normal_pair.h.
 *
 * The slave's `_accelerometer_kernel(h)` answers [address of P = [15, start,
 * sample_rate, filter_rate, noise_std, drift_per_sample, fault, fault_time, fault_end,
 * fault_bias_step, fault_noise_factor, measurement_range, resolution, time resolution,
 * most samples per step], address of the state's memory M = [filtered, bias, index,
 * time, value, sample_time, stuck, held] (float64), address of the generator's words
 * G = [state high, state low, increment high, increment low] (uint64), slots of
 * true_acceleration, measured_acceleration, sample_time, samples], or [] while a trace
 * is written. M and G are the slave's state's, P the slave's until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

#include "../mastsway_fmi/normal_pair.h"

typedef mastsway_u128 u128;

enum { NONE = 0, STUCK = 1, BIAS_STEP = 2, NOISE = 3 }; /* mastsway.sensors.AccelerometerFault */
enum { N_P = 15 };

typedef struct {
    const double *P;
    double *M;
    uint64_t *G;
    int32_t slot[4]; /* true_acceleration, measured_acceleration, sample_time, samples */
} Sensor;

static void *accelerometer_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer,
                                  double h) {
    (void)h; /* nothing of it depends on the step size */
    void *address[3];
    Sensor *k = answer->n == 7 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 1, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 4, 0, NULL, 3, k->slot + 1, K_ANY_OUTPUT);
    ok = ok && ((const double *)address[0])[0] == N_P; /* the parameters this C reads */
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = address[0];
    k->M = address[1];
    k->G = address[2];
    return k;
}

/* The filter a_f <- a + (a_f - a) exp(-rate max(dt, 0)), with Python's max. */
static double filter(double a, double filtered, double rate, double dt) {
    dt = 0.0 > dt ? 0.0 : dt;
    return a + (filtered - a) * exp(-rate * dt);
}

/* The step over (t, t + h] with the input held (AccelerometerState.step). Returns 0,
 * having changed nothing, for a non-finite input, a step holding more samples than P[14]
 * (samples_due refuses it, naming it) or a filter that overflows: Python steps and refuses. */
static int accelerometer_step(void *kernel, double *values, double time, double h) {
    Sensor *k = kernel;
    const double *P = k->P;
    double *M = k->M;
    double a = values[k->slot[0]];
    if (!isfinite(a)) return 0;
    double start = P[1], sample_rate = P[2], rate = P[3], fault = P[6], fault_time = P[7];
    /* samples_due: the last sample due, the time resolution's slack counted as due */
    double end = time + h;
    double last = (end - start + P[13] * fmax(1.0, fabs(end))) * sample_rate;
    double index = M[2];
    last = floor(last);
    if (!isfinite(last) || last - index > P[14]) return 0;
    double filtered = M[0], bias = M[1], value = M[4], sample_time = M[5], stuck = M[6],
           held = M[7];
    u128 state, increment;
    noise_load(k->G, &state, &increment);
    double t = time;
    while (index < last) {
        double t_n = start + (index + 1.0) / sample_rate;
        filtered = filter(a, filtered, rate, t_n - t);
        if (!isfinite(filtered)) return 0;
        t = t_n;
        double w, v;
        normal_pair(&state, increment, &w, &v);
        index += 1.0;
        bias += P[5] * v;
        /* accelerometer_sample */
        double b = bias;
        if (fault == BIAS_STEP && t_n >= fault_time) b += P[9];
        double factor = (fault == NOISE && t_n >= fault_time) ? P[10] : 1.0;
        double raw = filtered + b + P[4] * factor * w;
        double range = P[11], resolution = P[12];
        raw = -range > raw ? -range : raw; /* min(max(raw, -R), R), Python's */
        raw = range < raw ? range : raw;
        if (resolution > 0.0) raw = nearbyint(raw / resolution) * resolution; /* ties to even */
        if (fault == STUCK && fault_time <= t_n && t_n < P[8]) {
            if (stuck == 0.0) {
                stuck = 1.0;
                held = value;
            }
            raw = held;
        }
        value = raw;
        sample_time = time; /* made from the input held from the step's start */
    }
    filtered = filter(a, filtered, rate, end - t);
    if (!isfinite(filtered)) return 0;
    noise_keep(k->G, state);
    M[0] = filtered;
    M[1] = bias;
    M[2] = index;
    M[3] = end;
    M[4] = value;
    M[5] = sample_time;
    M[6] = stuck;
    M[7] = held;
    values[k->slot[1]] = value;
    values[k->slot[2]] = sample_time;
    values[k->slot[3]] = index + 1.0;
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_accelerometer_kernel",
    .kernel = accelerometer_kernel,
    .step = accelerometer_step,
    .publish = NULL, /* no output follows its input directly */
    .drop = free,
};
