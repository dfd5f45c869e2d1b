/*
 * The WheelEncoder's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway.sensors.EncoderState.step, samples_due, position and velocity, the
 * same operations in the same order (README.md here, "Native step").
 *
 * The slave's `_encoder_kernel(h)` answers [address of P = [11, start, sample_rate,
 * distance_per_count, window W, fault, fault_time, time resolution, most samples per
 * step, most counts, count offset], address of the state's memory M = [index, valid,
 * origin, sample_time, then the counts of the last W + 1 samples as a ring: sample n's
 * at 4 + n mod (W + 1)], slots of true_position, measured_position, measured_velocity,
 * signal_valid, sample_time, samples], or [] while a trace is written. M is the slave's
 * state's, P the slave's until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

enum { LOST = 1 }; /* mastsway.sensors.EncoderFault */
enum { N_P = 11 };
#define MAX_WINDOW 100000.0 /* WheelEncoder: at most 1e5 samples in the window */

typedef struct {
    const double *P;
    double *M;
    int64_t ring; /* W + 1 */
    int32_t slot[6]; /* true_position, then the five outputs */
} Counter;

static void *encoder_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer,
                            double h) {
    (void)h; /* nothing of it depends on the step size */
    void *address[2];
    Counter *k = answer->n == 8 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 2, address, 1, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 3, 0, NULL, 5, k->slot + 1, K_ANY_OUTPUT);
    const double *P = ok ? address[0] : NULL;
    ok = ok && P[0] == N_P && P[4] >= 1.0 && P[4] <= MAX_WINDOW && P[4] == floor(P[4]);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->M = address[1];
    k->ring = (int64_t)P[4] + 1;
    return k;
}

/* The slot in M of sample n's count. */
static double *count_of(const Counter *k, double n) {
    return k->M + 4 + (int64_t)n % k->ring;
}

/* The step over (t, t + h] with the position held (EncoderState.step), then the outputs.
 * Returns 0, having changed nothing, for a non-finite input, a step holding more samples
 * than P[8] (samples_due refuses it, naming it) or a position more than P[9] counts from
 * the origin (_count refuses it): Python steps and refuses. */
static int encoder_step(void *kernel, double *values, double time, double h) {
    Counter *k = kernel;
    const double *P = k->P;
    double *M = k->M;
    double position = values[k->slot[0]];
    if (!isfinite(position)) return 0;
    double start = P[1], sample_rate = P[2], d = P[3];
    double end = time + h;
    double last = (end - start + P[7] * fmax(1.0, fabs(end))) * sample_rate;
    double index = M[0];
    last = floor(last);
    if (!isfinite(last) || last - index > P[8]) return 0;
    int valid = M[1] != 0.0, counted = 0;
    double count = 0.0;
    if (index < last) {
        while (index < last) {
            index += 1.0;
            double t_n = start + index / sample_rate;
            if (P[5] == LOST && t_n >= P[6]) valid = 0;
            double value;
            if (!valid) {
                value = *count_of(k, index - 1.0); /* the counts stop */
            } else {
                if (!counted) { /* at the first sample: nothing written yet */
                    double counts = (position - M[2]) / d + P[10];
                    if (!(fabs(counts) <= P[9])) return 0;
                    count = floor(counts);
                    counted = 1;
                }
                value = count;
            }
            *count_of(k, index) = value;
        }
        M[0] = index;
        M[1] = valid ? 1.0 : 0.0;
        M[3] = time; /* made from the input held from the step's start */
    }
    /* position, velocity: (N_n - N_{n-W}) d f_s / W */
    double newest = *count_of(k, index), oldest = *count_of(k, index + 1.0);
    values[k->slot[1]] = newest * d;
    values[k->slot[2]] = (newest - oldest) * d * sample_rate / P[4];
    values[k->slot[3]] = M[1];
    values[k->slot[4]] = M[3];
    values[k->slot[5]] = index + 1.0;
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_encoder_kernel",
    .kernel = encoder_kernel,
    .step = encoder_step,
    .publish = NULL, /* no output follows its input directly */
    .drop = free,
};
