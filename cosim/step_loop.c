/* The master's step loop in C (cosim/step_loop.py builds and calls it).
 *
 * The same arithmetic as the Python loop of cosim.master.cosimulate, in the
 * same order, on the same double precision values (compiled with
 * -ffp-contract=off: no fused multiply-add), so the two give the same numbers
 * to the bit. Per step k, from t = t0 + k h:
 *
 *   older <- start; start <- latest        (outputs at t_{k-1} and at t_k)
 *   source = start (Jacobi) or latest (Gauss-Seidel)
 *   for each target, in order:
 *     u_j = f source_i + o      (an interpolated ramp: f start_i + o)
 *     fmi2SetReal(u)
 *     r = f (source_i - start_i) / h   (interpolated)
 *       = f (source_i - older_i) / h   (extrapolated, k > 0; else 0)
 *     fmi2SetRealInputDerivatives(r, order 1)
 *     fmi2DoStep(t, h, noSetFMUStatePriorToCurrentPoint = true)
 *     fmi2GetReal(its outputs) into its slice of latest
 *   row k+1 = [t0 + (k+1) h, latest at the recorded indices]
 *
 * A call that returns more than fmi2Warning stops the loop; what failed is
 * written to *failure for the Python side to report with the FMU's message.
 * Only the FMI 2.0 function types are needed, declared here.
 */
#include <stddef.h>
#include <string.h>

typedef unsigned int vr_t;
typedef int (*set_real_t)(void *, const vr_t *, size_t, const double *);
typedef int (*get_real_t)(void *, const vr_t *, size_t, double *);
typedef int (*set_derivatives_t)(void *, const vr_t *, size_t, const int *, const double *);
typedef int (*do_step_t)(void *, double, double, int);

/* One term of an input or of a rate: entry `to` of the values, from entry `from`
 * of the output vectors; interpolated: 1 for a ramp whose source has stepped. */
typedef struct {
    long long to, from, interpolated;
    double factor, offset;
} term_t;

typedef struct {
    void *instance;
    set_real_t set_real;
    get_real_t get_real;
    set_derivatives_t set_derivatives;
    do_step_t do_step;
    const long long *log_count; /* messages this instance has logged so far */
    /* inputs: n_inputs references and values; n_terms terms fill the values */
    long long n_inputs, n_terms;
    const vr_t *input_refs;
    double *input_values;
    const term_t *terms;
    /* input rates (0: none) */
    long long n_rates;
    const vr_t *rate_refs;
    const int *rate_orders;
    double *rate_values;
    const term_t *rate_terms;
    /* outputs read after the step (0: none), into their slice of latest */
    long long n_reads;
    const vr_t *read_refs;
    double *read_values;
} target_t;

typedef struct {
    long long step, target, call, status, first_log;
} failure_t;

enum { CALL_SET = 0, CALL_DERIVATIVES = 1, CALL_STEP = 2, CALL_GET = 3 };

static int failed(failure_t *failure, long long k, long long j, long long call, int status,
                  long long first) {
    failure->step = k;
    failure->target = j;
    failure->call = call;
    failure->status = status;
    failure->first_log = first;
    return 1;
}

/* Steps k0 .. k1-1. Returns 0, or 1 with *failure filled. */
__attribute__((visibility("default"))) int mastsway_steps(
    const target_t *targets, long long n_targets, double *latest, double *start, double *older,
    long long n_values, long long k0, long long k1, double t0, double h, int jacobi,
    double *rows, long long n_columns, const long long *recorded, failure_t *failure) {
    size_t bytes = (size_t)n_values * sizeof(double);
    for (long long k = k0; k < k1; k++) {
        double t = t0 + (double)k * h;
        if (bytes) {
            memcpy(older, start, bytes);
            memcpy(start, latest, bytes);
        }
        const double *source = jacobi ? start : latest;
        for (long long j = 0; j < n_targets; j++) {
            const target_t *g = &targets[j];
            long long first;
            int status;
            if (g->n_inputs) {
                for (long long m = 0; m < g->n_terms; m++) {
                    const term_t *e = &g->terms[m];
                    const double *at = e->interpolated ? start : source;
                    g->input_values[e->to] = e->factor * at[e->from] + e->offset;
                }
                first = *g->log_count;
                status = g->set_real(g->instance, g->input_refs, (size_t)g->n_inputs,
                                     g->input_values);
                if (status > 1) return failed(failure, k, j, CALL_SET, status, first);
                if (g->n_rates) {
                    for (long long m = 0; m < g->n_rates; m++) {
                        const term_t *e = &g->rate_terms[m];
                        double r;
                        if (e->interpolated)
                            r = e->factor * (source[e->from] - start[e->from]) / h;
                        else if (k > 0)
                            r = e->factor * (source[e->from] - older[e->from]) / h;
                        else
                            r = 0.0;
                        g->rate_values[e->to] = r;
                    }
                    first = *g->log_count;
                    status = g->set_derivatives(g->instance, g->rate_refs, (size_t)g->n_rates,
                                                g->rate_orders, g->rate_values);
                    if (status > 1) return failed(failure, k, j, CALL_DERIVATIVES, status, first);
                }
            }
            first = *g->log_count;
            status = g->do_step(g->instance, t, h, 1);
            if (status > 1) return failed(failure, k, j, CALL_STEP, status, first);
            if (g->n_reads) {
                first = *g->log_count;
                status = g->get_real(g->instance, g->read_refs, (size_t)g->n_reads,
                                     g->read_values);
                if (status > 1) return failed(failure, k, j, CALL_GET, status, first);
            }
        }
        double *row = rows + (size_t)(k + 1) * (size_t)n_columns;
        row[0] = t0 + (double)(k + 1) * h;
        for (long long c = 1; c < n_columns; c++) row[c] = latest[recorded[c - 1]];
    }
    return 0;
}
