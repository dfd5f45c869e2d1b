/*
 * The ReachLqg's native step (fmu_src/fmi_runtime/native_model.h is the contract): the C
 * of mastsway.reach_lqg.ReachLqgState.step, the same operations in the same order, every
 * sum left to right (README.md here, "Native step").
 *
 * The slave's `_lqg_kernel(h)` answers [address of P = [N_P, h, N (the number of
 * gains J), speed_limit, feedforward, sample_delay, command_timing, K (6), Phi (N x N
 * by rows), Gamma_u (N), Gamma_a (N), C (2 x N by rows)], address of the gains L (J x N
 * x 2), address of the state's memory M = [prior (N), ahead (N), the command applied
 * over the last step, the drive's report of the last step, the command published, the
 * gain's index], slots of
 * measured_acceleration, measured_stroke, delivered_acceleration, speed_command,
 * deflection_estimate, deflection_rate_estimate, stroke_estimate, stroke_rate_estimate,
 * bias_estimate], or [] while a trace is written. M is the slave's state's; P and L
 * the slave's until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

/* the filter's states (mastsway.reach_lqg.STATES) */
#define N 9

enum {
    P_N, P_H, P_GAINS, P_LIMIT, P_FF, P_DELAY, P_TIMING, P_K, P_PHI = P_K + 6, P_GU = P_PHI + N * N,
    P_GA = P_GU + N, P_C = P_GA + N, N_P = P_C + 2 * N
};
enum { M_PRIOR = 0, M_AHEAD = N, M_U_LAST = 2 * N, M_A_LAST, M_PUBLISHED, M_INDEX };

typedef struct {
    const double *P, *L;
    double *M;
    /* the three inputs, then the six outputs */
    int32_t slot[9];
} Lqg;

static void *lqg_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[3];
    Lqg *k = answer->n == 12 ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 3, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 6, 0, NULL, 6, k->slot + 3, K_ANY_OUTPUT);
    const double *P = ok ? address[0] : NULL;
    /* the parameters this C reads, for this step size */
    ok = ok && P[P_N] == N_P && P[P_H] == mastsway_resolved_step(h) && P[P_GAINS] >= 1.0 &&
         P[P_GAINS] == floor(P[P_GAINS]) && (P[P_DELAY] == 0.0 || P[P_DELAY] == 1.0) &&
         (P[P_TIMING] == 0.0 || P[P_TIMING] == 1.0);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->L = address[1];
    k->M = address[2];
    return k;
}

/* sum_j a_j b_j from the first term on (mastsway.observer.in_order_dot) */
static double dot(const double *a, const double *b, int n) {
    double acc = a[0] * b[0];
    for (int j = 1; j < n; j++) acc += a[j] * b[j];
    return acc;
}

static void lqg_publish(void *kernel, double *v) {
    Lqg *k = kernel;
    const double *M = k->M;
    v[k->slot[3]] = M[M_PUBLISHED];
    for (int i = 0; i < 4; i++) v[k->slot[4 + i]] = M[M_AHEAD + i];
    v[k->slot[8]] = M[M_AHEAD + 6];
}

/* -K z + k_ff a within +-v_max, Python's min(max(u, -limit), limit) */
static double command(const double *P, const double *z, double a) {
    double u = dot(P + P_K, z, 6) + P[P_FF] * a;
    double limit = P[P_LIMIT];
    u = -limit > u ? -limit : u;
    return limit < u ? limit : u;
}

/* Correct the prior of the samples' instant, predict it to the step's end, the
 * command (ReachLqgState.step); returns 0, having changed nothing, for an input or a
 * result not finite. */
static int lqg_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is P[P_H] */
    Lqg *k = kernel;
    const double *P = k->P;
    double *M = k->M;
    double measured[2] = {v[k->slot[0]], v[k->slot[1]]}, a = v[k->slot[2]];
    if (!isfinite(measured[0]) || !isfinite(measured[1]) || !isfinite(a)) return 0;
    double n_gains = P[P_GAINS];
    double index = M[M_INDEX] < n_gains - 1.0 ? M[M_INDEX] : n_gains - 1.0;
    const double *L = k->L + 2 * N * (size_t)index;
    const double *prior = M + M_PRIOR;
    double innovation[2], x[N], now[N], ahead[N];
    for (int i = 0; i < 2; i++) innovation[i] = measured[i] - dot(P + P_C + N * i, prior, N);
    for (int i = 0; i < N; i++)
        x[i] = prior[i] + (L[2 * i] * innovation[0] + L[2 * i + 1] * innovation[1]);
    if (P[P_DELAY] == 1.0) {
        double u_last = M[M_U_LAST], a_last = M[M_A_LAST];
        for (int i = 0; i < N; i++)
            now[i] = dot(P + P_PHI + N * i, x, N) + P[P_GU + i] * u_last + P[P_GA + i] * a_last;
        for (int i = 0; i < N; i++) x[i] = now[i];
    }
    int timing = P[P_TIMING] == 1.0;
    double u = timing ? M[M_PUBLISHED] : command(P, x, a);
    int finite = 1;
    for (int i = 0; i < N; i++) {
        ahead[i] = dot(P + P_PHI + N * i, x, N) + P[P_GU + i] * u + P[P_GA + i] * a;
        finite = finite && isfinite(ahead[i]);
    }
    double published = timing ? command(P, ahead, a) : u;
    if (!finite || !isfinite(published)) return 0;
    int delayed = P[P_DELAY] == 1.0;
    for (int i = 0; i < N; i++) {
        M[M_PRIOR + i] = delayed ? x[i] : ahead[i];
        M[M_AHEAD + i] = ahead[i];
    }
    M[M_U_LAST] = u;
    M[M_A_LAST] = a;
    M[M_PUBLISHED] = published;
    M[M_INDEX] = index + 1.0 < n_gains - 1.0 ? index + 1.0 : n_gains - 1.0;
    lqg_publish(k, v);
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_lqg_kernel",
    .kernel = lqg_kernel,
    .step = lqg_step,
    .publish = lqg_publish,
    .drop = free,
};
