/*
 * The plants' linear step, shared by their native steps' tables: the LumpedPlant's
 * (native_linear_plant.c here) and the ContinuousPlant's
 * (fmu_src/continuous_plant/native_continuous_plant.c), each FMU's binary holding one
 * table (fmu_src/fmi_runtime/native_model.h). Static functions only: nothing global.
 *
 * A plant's step is one mat-vec, [x'; u'; y'] = M [x; u; r] over the step size h
 * (M = [Phi, Gamma0, Gamma1; 0, I, h I; C Phi, C Gamma0 + D, C Gamma1 + h D],
 * LinearPlantSlave._step_matrix), each row summed from the first column on as
 * linear_plant.sequential_matvec sums it; then the outputs that are forms of the
 * new state (mastsway.lumped.StateForm: sums of weighted linear or squared terms),
 * with the operations of StateForm.value in their order.
 *
 * The slave's `_linear_kernel(h)` answers [address of M (rows x (n + 2m),
 * row-major), rows, n, m, addresses of its state (n), rate (m), step-rows
 * (rows - n - m), step-inputs (m) and meta (3: rows valid, inputs version, steps)
 * arrays, the slot of each input (m), the slot of each output row (rows - n - m, -1:
 * not written here), address of the forms, length of the forms, address of D
 * ((rows - n - m) x m, by rows)]; the forms are
 * [slot, 1 linear / 2 quadratic, scale, T, then T x (weight, n coefficients)], one
 * after the other. The arrays are the slave's for the instance's life; M and the
 * forms stay alive until its next call.
 */
#ifndef MASTSWAY_LINEAR_PLANT_STEP_H
#define MASTSWAY_LINEAR_PLANT_STEP_H

#include "native_model.h"

#include <math.h>
#include <stdlib.h>

typedef struct {
    const double *M;
    size_t rows, n, m;
    double *state, *rates, *rows_out, *inputs, *meta;
    int32_t *in;  /* slot of each of the m inputs */
    int32_t *out; /* slot of each output row (-1: not written here) */
    double *z;    /* scratch: z (n + 2m), then the product (rows) */
    const double *forms;
    size_t forms_len;
    const double *D; /* output rows x m, by rows */
} Kernel;

static void linear_drop(void *kernel) {
    Kernel *k = kernel;
    if (k == NULL) return;
    free(k->in);
    free(k->out);
    free(k->z);
    free(k);
}

static void *linear_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    (void)h; /* M is the slave's for h: its rows are what the Python step multiplies */
    const intptr_t *a = answer->item;
    long rows = answer->n >= 9 ? (long)a[1] : -1;
    long n = answer->n >= 9 ? (long)a[2] : -1;
    long m = answer->n >= 9 ? (long)a[3] : -1;
    if (!(n > 0 && m > 0 && rows > n + m && rows < 10000 &&
          answer->n == (size_t)(12 + m + (rows - n - m))))
        return NULL;
    size_t n_out = (size_t)(rows - n - m);
    Kernel *k = calloc(1, sizeof *k);
    if (k == NULL) return NULL;
    k->in = malloc((size_t)m * sizeof *k->in);
    k->out = malloc(n_out * sizeof *k->out);
    k->z = malloc((size_t)(n + 2 * m + rows) * sizeof *k->z);
    void *matrix[1], *arrays[5], *forms[1], *feed[1];
    /* the inputs' slots must be inputs', the output rows' outputs' (or -1) */
    int ok = k->in != NULL && k->out != NULL && k->z != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, 1, matrix, 0, NULL, 0) &&
             mastsway_parse_kernel(fmu, answer, 4, 5, arrays, (size_t)m, k->in, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 9 + (size_t)m, 0, NULL, n_out, k->out,
                                   K_ANY_OUTPUT | K_OPTIONAL) &&
             mastsway_parse_kernel(fmu, answer, answer->n - 3, 1, forms, 0, NULL, 0) &&
             mastsway_parse_kernel(fmu, answer, answer->n - 1, 1, feed, 0, NULL, 0);
    long forms_len = ok ? (long)a[answer->n - 2] : -1;
    ok = ok && forms_len >= 0 && forms_len < 100000;
    const double *f = ok ? forms[0] : NULL;
    for (long pos = 0; ok && pos < forms_len;) {
        ok = pos + 4 <= forms_len && (f[pos + 1] == 1.0 || f[pos + 1] == 2.0) &&
             f[pos + 3] >= 1.0 && f[pos + 3] < 1000.0;
        long slot = ok ? (long)f[pos] : -1, terms = ok ? (long)f[pos + 3] : 0;
        ok = ok && (double)slot == f[pos] && mastsway_slot_has(fmu, slot, K_ANY_OUTPUT);
        pos += 4 + terms * (1 + n);
        ok = ok && pos <= forms_len;
    }
    if (!ok) {
        linear_drop(k);
        return NULL;
    }
    k->M = matrix[0];
    k->rows = (size_t)rows;
    k->n = (size_t)n;
    k->m = (size_t)m;
    k->state = arrays[0];
    k->rates = arrays[1];
    k->rows_out = arrays[2];
    k->inputs = arrays[3];
    k->meta = arrays[4];
    k->forms = f;
    k->forms_len = (size_t)forms_len;
    k->D = feed[0];
    return k;
}

/* The step [x'; u'; y'] = M [x; u; r] as LinearPlantSlave.do_step computes it.
 * Returns 0 without changing anything when an input or a result is not finite. */
static int linear_step(void *kernel, double *v, double t, double h) {
    (void)t;
    (void)h;
    Kernel *k = kernel;
    size_t n = k->n, m = k->m, rows = k->rows, cols = n + 2 * m;
    double *z = k->z, *y = z + cols;
    double total = 0.0;
    for (size_t i = 0; i < n; i++) z[i] = k->state[i];
    for (size_t i = 0; i < m; i++) {
        z[n + i] = v[k->in[i]];
        total += z[n + i];
        z[n + m + i] = k->rates[i];
    }
    if (!isfinite(total)) return 0;
    total = 0.0;
    for (size_t r = 0; r < rows; r++) {
        const double *row = k->M + r * cols;
        double sum = 0.0;
        for (size_t c = 0; c < cols; c++) sum += row[c] * z[c];
        y[r] = sum;
        total += sum;
    }
    if (!isfinite(total)) return 0;
    for (size_t i = 0; i < n; i++) k->state[i] = y[i];
    int ramped = 0;
    for (size_t i = 0; i < m; i++) ramped |= k->rates[i] != 0.0;
    if (ramped) { /* the rates are consumed: the inputs are now u + r h */
        for (size_t i = 0; i < m; i++) {
            k->rates[i] = 0.0;
            v[k->in[i]] = y[n + i];
        }
        v[0] += 1.0;
    }
    for (size_t i = 0; i < m; i++) k->inputs[i] = y[n + i];
    for (size_t r = n + m; r < rows; r++) {
        k->rows_out[r - n - m] = y[r];
        if (k->out[r - n - m] >= 0) v[k->out[r - n - m]] = y[r];
    }
    /* the forms of the new state, as mastsway.lumped.StateForm.value sums them */
    const double *f = k->forms, *x = k->state;
    for (size_t pos = 0; pos < k->forms_len;) {
        int quadratic = f[pos + 1] == 2.0;
        double scale = f[pos + 2], sum = 0.0;
        size_t slot = (size_t)f[pos], terms = (size_t)f[pos + 3];
        pos += 4;
        for (size_t i = 0; i < terms; i++, pos += 1 + n) {
            double s = 0.0;
            for (size_t c = 0; c < n; c++) s += f[pos + 1 + c] * x[c];
            double term = f[pos] * (quadratic ? s * s : s);
            sum = i == 0 ? term : sum + term;
        }
        v[slot] = scale * sum;
    }
    k->meta[0] = 1.0;  /* the step rows are valid ... */
    k->meta[1] = v[0]; /* ... for the inputs as they are now */
    k->meta[2] += 1.0; /* one more step */
    return 1;
}

/* LinearPlantSlave._output_rows after an input set: y + D (u - u_step) for every
 * row the step writes, each row of D summed in order from the first input (an output
 * no input feeds keeps its value to the bit). */
static void linear_publish(void *kernel, double *v) {
    const Kernel *l = kernel;
    size_t m = l->m, n_out = l->rows - l->n - l->m;
    for (size_t r = 0; r < n_out; r++) {
        if (l->out[r] < 0) continue;
        double acc = 0.0;
        for (size_t j = 0; j < m; j++) acc += l->D[r * m + j] * (v[l->in[j]] - l->inputs[j]);
        v[l->out[r]] = l->rows_out[r] + acc;
    }
}

#endif
