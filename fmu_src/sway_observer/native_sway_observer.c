/*
 * The SwayObserver's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_sway_observer.SwayObserver.do_step and _outputs and of
 * mastsway.observer.ObserverState.step, _accelerometer_plausible and feedback,
 * kalman_correction, solve_in_order and kalman_prediction, the same operations in the
 * same order: every sum from its first term on, as in_order_dot sums (README.md here,
 * "Native step").
 *
 * The slave's `_observer_kernel(h)` answers [address of P (the parameters for h:
 * mastsway_sway_observer.KERNEL_HEADER), address of the observer's memory
 * (mastsway.observer.M_*), address of its time (1), length of P, length of the
 * memory, slots of the 9 inputs (SwayObserver.INPUTS), slots of the 12 outputs
 * (SwayObserver._OUTPUTS)], or [] while a trace is written. The memory and the time
 * are the slave's for the observer's life (a restore or a new configuration drops the
 * kernel), P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

/* mastsway.observer.M_*: the observer's memory */
enum {
    M_Z = 0,
    M_P = 6,
    M_REF = 42,
    M_LAST = 47,
    M_HAS_LAST,
    M_ACC_TIME,
    M_HAS_ACC_TIME,
    M_ENC_TIME,
    M_HAS_ENC_TIME,
    M_ACC_COUNT,
    M_ENC_COUNT,
    M_HAS_COUNTS,
    M_UNCHANGED,
    M_JUMPS,
    M_OUTLIER_COUNT,
    M_OUTLIERS /* 59: then bias_jump_samples places */
};

/* mastsway_sway_observer.KERNEL_HEADER: the parameters */
enum {
    P_H = 0,
    P_LEARNT,
    P_OWN,
    P_STUCK,
    P_THRESHOLD,
    P_JUMP_SAMPLES,
    P_FILTER_DELAY,
    P_ENCODER_ROWS,
    P_ACCELEROMETER_ROWS,
    P_PHI = 9,
    P_GAMMA = 45,
    P_QD = 51,
    P_R = 87,
    P_PHI_REF = 96,
    P_GAMMA_A = 121,
    P_GAMMA_U = 126,
    P_GAIN = 131,
    P_DRIVE_ROW = 136, /* the drive report's row of C' and its offset (age 0) */
    P_FIRST_ROW = 143  /* the encoder's rows, then the accelerometer's */
};
/* a measurement row: the ages it is for (lowest, highest before rounding), C'_i, o_i */
enum { R_LO = 0, R_HI, R_C, R_OFFSET = 8, R_SIZE = 9 };

enum { N_INPUTS = 9, N_OUTPUTS = 12 };

typedef struct {
    const double *P;
    double *x; /* the observer's memory */
    double *time;
    const double *rows[2]; /* the encoder's and the accelerometer's measurement rows */
    size_t n_rows[2], room; /* how many of each; room for outliers (bias_jump_samples) */
    int32_t in[N_INPUTS], out[N_OUTPUTS];
} Observer;

static void *observer_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *address[3];
    Observer *k = answer->n == 5 + N_INPUTS + N_OUTPUTS ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 3, address, 0, NULL, 0) &&
             mastsway_parse_kernel(fmu, answer, 5, 0, NULL, N_INPUTS, k->in, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 5 + N_INPUTS, 0, NULL, N_OUTPUTS, k->out,
                                   K_ANY_OUTPUT);
    long n_p = ok ? (long)answer->item[3] : -1, n_x = ok ? (long)answer->item[4] : -1;
    const double *P = ok ? address[0] : NULL;
    ok = ok && n_p >= P_FIRST_ROW && n_p < 1000000 && n_x > M_OUTLIERS &&
         n_x <= M_OUTLIERS + 100000;
    /* the parameters are for this step size, their lengths and flags what they say */
    ok = ok && P[P_H] == mastsway_resolved_step(h) &&
         (P[P_LEARNT] == 0.0 || P[P_LEARNT] == 1.0) && (P[P_OWN] == 0.0 || P[P_OWN] == 1.0) &&
         P[P_JUMP_SAMPLES] == (double)(n_x - M_OUTLIERS) && P[P_ENCODER_ROWS] >= 0.0 &&
         P[P_ACCELEROMETER_ROWS] >= 0.0 && P[P_ENCODER_ROWS] < 100.0 &&
         P[P_ACCELEROMETER_ROWS] < 100.0 &&
         (double)n_p == P_FIRST_ROW + (P[P_ENCODER_ROWS] + P[P_ACCELEROMETER_ROWS]) * R_SIZE;
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->x = address[1];
    k->time = address[2];
    k->n_rows[0] = (size_t)P[P_ENCODER_ROWS];
    k->n_rows[1] = (size_t)P[P_ACCELEROMETER_ROWS];
    k->rows[0] = P + P_FIRST_ROW;
    k->rows[1] = k->rows[0] + k->n_rows[0] * R_SIZE;
    k->room = (size_t)(n_x - M_OUTLIERS);
    return k;
}

/* sum_k a[k sa] b[k sb] from the first term on (mastsway.observer.in_order_dot) */
static double dot(const double *a, size_t sa, const double *b, size_t sb, size_t n) {
    double acc = a[0] * b[0];
    for (size_t i = 1; i < n; i++) acc += a[i * sa] * b[i * sb];
    return acc;
}

static int sign(double x) { return (x > 0.0) - (x < 0.0); }

/* ObserverState._measurement: the row of C' (and its offset after it) of measurement i
 * (0 the encoder, 1 the accelerometer) for a sample `age` old before it is resolved,
 * or NULL when the kernel has none for that age (the step is then Python's). */
static const double *measurement(const Observer *k, int i, double age) {
    for (size_t r = 0; r < k->n_rows[i]; r++) {
        const double *row = k->rows[i] + r * R_SIZE;
        if (row[R_LO] <= age && age <= row[R_HI]) return row + R_C;
    }
    return NULL;
}

/* ObserverState.feedback: u = -K (z[:4] - ref[:4], ref[4]); 0 without own feedback and
 * while the accelerometer counts as stuck. */
static double feedback(const double *P, const double *x) {
    if (P[P_OWN] == 0.0 || x[M_UNCHANGED] >= P[P_STUCK]) return 0.0;
    double e[5];
    for (int i = 0; i < 4; i++) e[i] = x[M_Z + i] - x[M_REF + i];
    e[4] = x[M_REF + 4];
    return -dot(P + P_GAIN, 1, e, 1, 5);
}

/* solve_in_order: S X = B for S m x m (changed), X = B m x 6 in place */
static void solve(int m, double a[3][3], double x[3][6]) {
    for (int col = 0; col < m; col++) {
        double pivot = a[col][col];
        for (int row = col + 1; row < m; row++) {
            double f = a[row][col] / pivot;
            for (int j = col + 1; j < m; j++) a[row][j] = a[row][j] - f * a[col][j];
            for (int j = 0; j < 6; j++) x[row][j] = x[row][j] - f * x[col][j];
        }
    }
    for (int row = m - 1; row >= 0; row--) {
        for (int j = 0; j < 6; j++) {
            double value = x[row][j];
            for (int col = row + 1; col < m; col++) value = value - a[row][col] * x[col][j];
            x[row][j] = value / a[row][row];
        }
    }
}

/* kalman_correction: S = (C P) C^T + R, K^T = S^-1 (C P), z += K (m - C z),
 * P = (I - K C) P (I - K C)^T + (K R) K^T */
static void correct(double *z, double *p, int m, const double *cm[3], double rm[3][3],
                    const double measured[3]) {
    double cp[3][6], s[3][3], kt[3][6], innovation[3], k[6][3], cmc[6][3], rmc[3][3];
    double ikc[36], t[36], kr[6][3], zn[6], pn[36];
    for (int a = 0; a < m; a++)
        for (int j = 0; j < 6; j++) cp[a][j] = kt[a][j] = dot(cm[a], 1, p + j, 6, 6);
    for (int a = 0; a < m; a++)
        for (int b = 0; b < m; b++) s[a][b] = dot(cp[a], 1, cm[b], 1, 6) + rm[a][b];
    solve(m, s, kt);
    for (int a = 0; a < m; a++) innovation[a] = measured[a] - dot(cm[a], 1, z, 1, 6);
    for (int i = 0; i < 6; i++)
        for (int a = 0; a < m; a++) k[i][a] = kt[a][i];
    for (int i = 0; i < 6; i++) zn[i] = z[i] + dot(k[i], 1, innovation, 1, (size_t)m);
    for (int j = 0; j < 6; j++)
        for (int a = 0; a < m; a++) cmc[j][a] = cm[a][j];
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            ikc[6 * i + j] = (i == j ? 1.0 : 0.0) - dot(k[i], 1, cmc[j], 1, (size_t)m);
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) t[6 * i + j] = dot(ikc + 6 * i, 1, p + j, 6, 6);
    for (int b = 0; b < m; b++)
        for (int a = 0; a < m; a++) rmc[b][a] = rm[a][b];
    for (int i = 0; i < 6; i++)
        for (int b = 0; b < m; b++) kr[i][b] = dot(k[i], 1, rmc[b], 1, (size_t)m);
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            pn[6 * i + j] = dot(t + 6 * i, 1, ikc + 6 * j, 1, 6) +
                            dot(kr[i], 1, k[j], 1, (size_t)m);
    memcpy(z, zn, sizeof zn);
    memcpy(p, pn, sizeof pn);
}

/* kalman_prediction: z = Phi z + Gamma r, P = (Phi P) Phi^T + Qd, then (P + P^T) / 2 */
static void predict(const double *P, double *z, double *p, double request) {
    const double *phi = P + P_PHI, *gamma = P + P_GAMMA, *qd = P + P_QD;
    double zn[6], t[36], pn[36];
    for (int i = 0; i < 6; i++) zn[i] = dot(phi + 6 * i, 1, z, 1, 6) + gamma[i] * request;
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) t[6 * i + j] = dot(phi + 6 * i, 1, p + j, 6, 6);
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++)
            pn[6 * i + j] = dot(t + 6 * i, 1, phi + 6 * j, 1, 6) + qd[6 * i + j];
    for (int i = 0; i < 6; i++)
        for (int j = 0; j < 6; j++) p[6 * i + j] = 0.5 * (pn[6 * i + j] + pn[6 * j + i]);
    memcpy(z, zn, sizeof zn);
}

/* SwayObserver.do_step: ObserverState.step from t over the resolved h, then every
 * output. Works on a copy of the memory and writes it back only when the step is
 * done: returns 0, having changed nothing, where Python refuses the step (an input
 * not finite, samples lost, an estimate not finite) or where it is not this kernel's
 * (samples of an age it has no model for, a variance that is not a number). */
static int observer_step(void *kernel, double *v, double t, double step_size) {
    Observer *k = kernel;
    const double *P = k->P;
    double h = P[P_H], in[N_INPUTS];
    for (int i = 0; i < N_INPUTS; i++) {
        in[i] = v[k->in[i]];
        if (!isfinite(in[i])) return 0; /* check_inputs_finite names it */
    }
    double acc = in[0], enc = in[1], valid = in[2], ff = in[3], delivered = in[4];
    double acc_time = in[5], enc_time = in[6], acc_n = in[7], enc_n = in[8];
    double s[M_OUTLIERS];
    memcpy(s, k->x, sizeof s);
    double n_outliers = s[M_OUTLIER_COUNT];
    if (!(n_outliers >= 0.0 && n_outliers < (double)k->room)) return 0;
    size_t n_out = (size_t)n_outliers;
    if ((double)n_out != n_outliers) return 0;
    double correction = feedback(P, s);
    double request = ff + correction;
    int new_acc = 1, new_enc = 1;
    double interval = h;
    if (P[P_LEARNT] != 0.0) {
        int counted = s[M_HAS_COUNTS] != 0.0;
        if (counted && (acc_n - s[M_ACC_COUNT] > 1.0 || enc_n - s[M_ENC_COUNT] > 1.0))
            return 0; /* samples lost: Python refuses the step */
        new_acc = !counted || acc_n != s[M_ACC_COUNT];
        new_enc = !counted || enc_n != s[M_ENC_COUNT];
        if (s[M_HAS_ACC_TIME] != 0.0) interval = acc_time - s[M_ACC_TIME];
        s[M_ACC_TIME] = acc_time;
        s[M_HAS_ACC_TIME] = 1.0;
        s[M_ENC_TIME] = enc_time;
        s[M_HAS_ENC_TIME] = 1.0;
        s[M_ACC_COUNT] = acc_n;
        s[M_ENC_COUNT] = enc_n;
        s[M_HAS_COUNTS] = 1.0;
    }
    if (new_acc) { /* the stuck check */
        if (s[M_HAS_LAST] != 0.0 && acc == s[M_LAST])
            s[M_UNCHANGED] += interval;
        else
            s[M_UNCHANGED] = 0.0;
        s[M_LAST] = acc;
        s[M_HAS_LAST] = 1.0;
    }
    int used = s[M_UNCHANGED] < P[P_STUCK];
    double *z = s + M_Z, *p = s + M_P, *ref = s + M_REF;
    /* the samples used, each with its row of C' and offset (rows[a][6]): the ages before
     * they are resolved to 1 ns (ObserverState.sample_age); the fixed ages' rows match any */
    const double *rows[3];
    int used_rows[3], m = 0, append = 0;
    double pending = 0.0;
    if (valid >= 0.5 && new_enc) {
        rows[m] = measurement(k, 0, t - enc_time);
        if (rows[m] == NULL) return 0;
        used_rows[m++] = 0;
    }
    if (new_acc && used) { /* ObserverState._accelerometer_plausible */
        const double *row = measurement(k, 1, t - acc_time + P[P_FILTER_DELAY]);
        if (row == NULL) return 0;
        const double *outliers = k->x + M_OUTLIERS;
        double sample = acc + row[6] * request;
        double innovation = sample - dot(row, 1, z, 1, 6), rp[6];
        for (int j = 0; j < 6; j++) rp[j] = dot(row, 1, p + j, 6, 6);
        double variance = dot(rp, 1, row, 1, 6) + P[P_R + 4];
        if (!(variance >= 0.0)) return 0; /* Python's math.sqrt decides */
        double sigma = sqrt(variance);
        if (!isfinite(innovation) || !isfinite(sigma)) return 0;
        if (fabs(innovation) <= P[P_THRESHOLD] * sigma) {
            n_out = 0;
            rows[m] = row;
            used_rows[m++] = 1;
        } else {
            if (n_out > 0 && sign(outliers[n_out - 1]) != sign(innovation)) n_out = 0;
            if (n_out + 1 < k->room) { /* one more outlier in a row */
                pending = innovation;
                append = 1;
                n_out += 1;
            } else { /* a jump of the bias: their mean, summed in order */
                double total = 0.0;
                for (size_t i = 0; i < n_out; i++) total += outliers[i];
                total += innovation;
                double jump = total / (double)(n_out + 1);
                z[5] += jump;
                p[35] += jump * jump;
                s[M_JUMPS] += 1.0;
                n_out = 0;
            }
        }
    }
    if (new_acc || new_enc) { /* the drive's report with the samples */
        rows[m] = P + P_DRIVE_ROW;
        used_rows[m++] = 2;
    }
    if (m > 0) {
        const double samples[3] = {enc, acc, delivered};
        double rm[3][3], measured[3];
        for (int a = 0; a < m; a++) {
            measured[a] = samples[used_rows[a]] + rows[a][6] * request;
            for (int b = 0; b < m; b++) rm[a][b] = P[P_R + 3 * used_rows[a] + used_rows[b]];
        }
        correct(z, p, m, rows, rm, measured);
    }
    predict(P, z, p, request);
    double rn[5];
    for (int i = 0; i < 5; i++)
        rn[i] = dot(P + P_PHI_REF + 5 * i, 1, ref, 1, 5) + P[P_GAMMA_A + i] * delivered +
                P[P_GAMMA_U + i] * correction;
    memcpy(ref, rn, sizeof rn);
    for (int i = M_Z; i < M_LAST; i++)
        if (!isfinite(s[i])) return 0; /* Python refuses the step, naming the estimate */
    /* done: the memory, the time and the outputs */
    s[M_OUTLIER_COUNT] = (double)n_out;
    if (append) k->x[M_OUTLIERS + n_out - 1] = pending;
    memcpy(k->x, s, sizeof s);
    *k->time = t + step_size;
    const double *x = k->x;
    double tip = x[M_Z + 1] + x[M_Z + 3];
    const double outputs[N_OUTPUTS] = {
        x[M_Z + 1], tip, x[M_Z + 2], x[M_Z + 3], x[M_Z + 4], x[M_Z + 5], x[M_REF + 2],
        tip - x[M_REF + 3], feedback(P, x), x[M_UNCHANGED] < P[P_STUCK] ? 1.0 : 0.0,
        x[M_JUMPS], *k->time};
    for (int i = 0; i < N_OUTPUTS; i++) v[k->out[i]] = outputs[i];
    return 1;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_observer_kernel",
    .kernel = observer_kernel,
    .step = observer_step,
    .publish = NULL, /* no output depends directly on an input */
    .drop = free,
};
