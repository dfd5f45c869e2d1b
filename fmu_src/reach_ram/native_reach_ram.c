/*
 * The ReachRam's native step (fmu_src/fmi_runtime/native_model.h is the contract): the C
 * of mastsway.reach_ram.RamState.step, _measure, hydraulic_force, output_force and
 * pressure_limited and of ReachRam.end_stop_force, the same operations in the same order
 * (README.md here, "Native step"); the sensor's noise is ../mastsway_fmi/normal_pair.h.
 *
 * The slave's `_ram_kernel(h)` answers [address of P = [24, h, valve_order, Phi (3 x 3
 * by rows, padded with 0), Gamma (3), speed_limit, force_limit, oil_stiffness,
 * ram_damping, stroke_limit, end_stop_stiffness, end_stop_damping, position_noise,
 * position_resolution], address of the state's memory M = [q, q', X, q_bar,
 * flow_limited, spilled, measured] (float64), address of the sensor's generator words
 * G (4 uint64), slots of speed_command, stroke, stroke_rate, ram_force,
 * hydraulic_force, flow_speed, measured_stroke, flow_limited, pressure_limited,
 * end_stop_contact], or [] while a trace is written. M and G are the slave's state's,
 * P the slave's until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

#include "../mastsway_fmi/normal_pair.h"

enum {
    P_N, P_H, P_ORDER, P_PHI, P_GAMMA = P_PHI + 9, P_SPEED = P_GAMMA + 3, P_FORCE, P_OIL,
    P_DAMPING, P_STROKE, P_STOP_K, P_STOP_C, P_NOISE, P_RESOLUTION, N_P
};
enum { M_FLOW, M_FLOW_RATE, M_X, M_MEAN, M_LIMITED, M_SPILLED, M_MEASURED };

typedef struct {
    const double *P;
    double *M;
    uint64_t *G;
    /* speed_command, stroke, stroke_rate, then the seven outputs */
    int32_t slot[10];
} Ram;

static void *ram_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[3];
    Ram *k = answer->n == 13 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 3, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 6, 0, NULL, 7, k->slot + 3, K_ANY_OUTPUT);
    const double *P = ok ? address[0] : NULL;
    /* the parameters this C reads, for this step size */
    ok = ok && P[P_N] == N_P && P[P_H] == mastsway_resolved_step(h) &&
         (P[P_ORDER] == 1.0 || P[P_ORDER] == 2.0);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->M = address[1];
    k->G = address[2];
    return k;
}

/* min(max(x, lo), hi) with Python's max and min */
static double clip(double x, double lo, double hi) {
    double y = lo > x ? lo : x;
    return hi < y ? hi : y;
}

/* F_h = k_h (X - s) within +-F_max (RamState.hydraulic_force) */
static double hydraulic_force(const double *P, const double *M, double stroke) {
    double f_max = P[P_FORCE];
    return clip(P[P_OIL] * (M[M_X] - stroke), -f_max, f_max);
}

/* F_stop: -max(0, k_s (s - s_max) + c_s s') beyond +s_max, max(0, k_s (-s_max - s) -
 * c_s s') beyond -s_max, else 0 (ReachRam.end_stop_force, Python's max) */
static double end_stop_force(const double *P, double stroke, double rate) {
    double s_max = P[P_STROKE];
    if (stroke > s_max) {
        double v = P[P_STOP_K] * (stroke - s_max) + P[P_STOP_C] * rate;
        return -(v > 0.0 ? v : 0.0);
    }
    if (stroke < -s_max) {
        double v = P[P_STOP_K] * (-s_max - stroke) - P[P_STOP_C] * rate;
        return v > 0.0 ? v : 0.0;
    }
    return 0.0;
}

/* The outputs at the inputs as they are now (the slave's getters). */
static void ram_publish(void *kernel, double *v) {
    Ram *k = kernel;
    const double *P = k->P, *M = k->M;
    double stroke = v[k->slot[1]], rate = v[k->slot[2]];
    double f_h = hydraulic_force(P, M, stroke);
    v[k->slot[3]] = f_h - P[P_DAMPING] * rate + end_stop_force(P, stroke, rate);
    v[k->slot[4]] = f_h;
    v[k->slot[5]] = M[M_MEAN];
    v[k->slot[6]] = M[M_MEASURED];
    v[k->slot[7]] = M[M_LIMITED];
    v[k->slot[8]] = (M[M_SPILLED] != 0.0 || fabs(f_h) >= P[P_FORCE]) ? 1.0 : 0.0;
    v[k->slot[9]] = fabs(stroke) > P[P_STROKE] ? 1.0 : 0.0;
}

/* The step with the inputs held (RamState.step): the valve's rows summed left to right,
 * the flow limit, X, the relief valve, the sensor's sample of the stroke, then the
 * outputs. Returns 0, having changed nothing, for an input or a state that is not
 * finite: Python steps and refuses. */
static int ram_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is P[P_H] */
    Ram *k = kernel;
    const double *P = k->P;
    double *M = k->M;
    double command = v[k->slot[0]], stroke = v[k->slot[1]], rate = v[k->slot[2]];
    /* StateSlave.do_step: each input finite */
    if (!isfinite(command) || !isfinite(stroke) || !isfinite(rate)) return 0;
    int n = (int)P[P_ORDER];
    double h = P[P_H];
    double start[3] = {M[M_FLOW], n == 2 ? M[M_FLOW_RATE] : 0.0, 0.0}, z[3];
    for (int i = 0; i <= n; i++) {
        const double *row = P + P_PHI + 3 * i;
        double x = row[0] * start[0];
        for (int j = 1; j <= n; j++) x = x + row[j] * start[j];
        z[i] = x + P[P_GAMMA + i] * command;
    }
    double mean = z[n] / h;
    double limit = P[P_SPEED];
    double flow = clip(mean, -limit, limit);
    double x = M[M_X] + flow * h;
    double reach = P[P_FORCE] / P[P_OIL];
    double held = clip(x, stroke - reach, stroke + reach);
    double sum = z[0] + z[1];
    if (n == 2) sum = sum + z[2];
    if (!isfinite(held) || !isfinite(sum)) return 0;
    /* _measure: the first of a normal pair, then the resolution (ties to even) */
    mastsway_u128 state, increment;
    noise_load(k->G, &state, &increment);
    double w, unused;
    normal_pair(&state, increment, &w, &unused);
    double value = stroke + P[P_NOISE] * w;
    double d = P[P_RESOLUTION];
    double measured = d > 0.0 ? d * nearbyint(value / d) : value;
    if (!isfinite(measured)) return 0;
    noise_keep(k->G, state);
    for (int i = 0; i < n; i++) M[i] = z[i];
    M[M_X] = held;
    M[M_MEAN] = flow;
    M[M_LIMITED] = flow != mean ? 1.0 : 0.0;
    M[M_SPILLED] = held != x ? 1.0 : 0.0;
    M[M_MEASURED] = measured;
    ram_publish(k, v);
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_ram_kernel",
    .kernel = ram_kernel,
    .step = ram_step,
    .publish = ram_publish,
    .drop = free,
};
