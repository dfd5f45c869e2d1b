/*
 * The ContinuousPlant's native step (fmu_src/fmi_runtime/native_model.h is the
 * contract): the plants' linear step (fmu_src/mastsway_fmi/linear_plant_step.h, the C
 * of LinearPlantSlave.do_step), then the mechanical energy and the momentum of the
 * new state as mastsway.continuous.energy_and_momentum takes them, sums in order:
 *
 *     E = 0.5 sum_i v_i (sum_j M_ij v_j) + 0.5 sum_i r_i (sum_j K_ij r_j),
 *     p = sum_j M_0j v_j,
 *
 * r = (x_t, r_e), v = (v_t, r_e') from the state (x_t, v_t, r_e, r_e').
 *
 * After an input is set, the outputs y + D (u - u_step): the linear step's publish.
 *
 * The slave's `_continuous_kernel(h)` answers the linear step's answer
 * (linear_plant_step.h), then the address of [M by rows, K by rows (n x n each)], n,
 * and the slots of mechanical_energy and momentum; or [] while a trace is written.
 */
#include "native_model.h"

#include "../mastsway_fmi/linear_plant_step.h"

enum { EXTRA_ITEMS = 4 }; /* address of M and K, n, two slots */

typedef struct {
    Kernel *linear;
    const double *M, *K; /* n x n each, by rows */
    size_t n;
    int32_t slot[2]; /* mechanical_energy, momentum */
    double *rv;      /* scratch: r (n), then v (n) */
} Continuous;

static void continuous_drop(void *kernel) {
    Continuous *k = kernel;
    if (k == NULL) return;
    linear_drop(k->linear);
    free(k->rv);
    free(k);
}

static void *continuous_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer,
                               double h) {
    if (answer->n <= EXTRA_ITEMS) return NULL;
    /* the linear step's part: the answer without the energy's items */
    MastswayAnswer linear = {answer->item, answer->n - EXTRA_ITEMS};
    size_t first = linear.n;
    long n = (long)answer->item[first + 1];
    void *matrices[1];
    Continuous *k = calloc(1, sizeof *k);
    if (k == NULL) return NULL;
    k->linear = linear_kernel(fmu, &linear, h);
    /* the state is (x_t, v_t, r_e, r_e'): 2 n of it */
    int ok = k->linear != NULL && n > 0 && (size_t)(2 * n) == k->linear->n &&
             (k->rv = malloc(2 * (size_t)n * sizeof *k->rv)) != NULL &&
             mastsway_parse_kernel(fmu, answer, first, 1, matrices, 0, NULL, 0) &&
             mastsway_parse_kernel(fmu, answer, first + 2, 0, NULL, 2, k->slot, K_ANY_OUTPUT);
    if (!ok) {
        continuous_drop(k);
        return NULL;
    }
    k->n = (size_t)n;
    k->M = matrices[0];
    k->K = k->M + k->n * k->n;
    return k;
}

/* mastsway.continuous.in_order_quadratic: sum_i w_i (sum_j Q_ij w_j), every sum from
 * its first term on. */
static double in_order_quadratic(const double *Q, size_t n, const double *w) {
    double total = 0.0;
    for (size_t i = 0; i < n; i++) {
        double s = 0.0;
        for (size_t j = 0; j < n; j++) s += Q[i * n + j] * w[j];
        total += w[i] * s;
    }
    return total;
}

static int continuous_step(void *kernel, double *v, double t, double h) {
    Continuous *k = kernel;
    if (!linear_step(k->linear, v, t, h)) return 0;
    /* energy_and_momentum of the new state */
    const double *x = k->linear->state;
    size_t n = k->n, ne = n - 1;
    double *r = k->rv, *w = r + n;
    r[0] = x[0];
    w[0] = x[1];
    for (size_t i = 0; i < ne; i++) {
        r[1 + i] = x[2 + i];
        w[1 + i] = x[2 + ne + i];
    }
    double energy = 0.5 * in_order_quadratic(k->M, n, w) + 0.5 * in_order_quadratic(k->K, n, r);
    double momentum = 0.0;
    for (size_t j = 0; j < n; j++) momentum += k->M[j] * w[j];
    v[k->slot[0]] = energy;
    v[k->slot[1]] = momentum;
    return 1;
}

/* After an input set: the linear step's publish (the energy and momentum, of the
 * state, stay). */
static void continuous_publish(void *kernel, double *v) {
    Continuous *k = kernel;
    linear_publish(k->linear, v);
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_continuous_kernel",
    .kernel = continuous_kernel,
    .step = continuous_step,
    .publish = continuous_publish,
    .drop = continuous_drop,
};
