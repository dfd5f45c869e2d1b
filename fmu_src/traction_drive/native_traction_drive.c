/*
 * The TractionDrive's native step (fmu_src/fmi_runtime/native_model.h is the contract):
 * the C of mastsway_traction_drive.TractionDrive.do_step and its outputs, of
 * mastsway.drive.DriveState.request and step and of StampedRequests.receive and at,
 * the same operations in the same order (README.md here, "Native step").
 *
 * The slave's `_drive_kernel(h)` answers [address of P (below), address of the state
 * x = [a, a', a_op, a_op'] (4), address of the acting stamped request (1), with
 * corrective_timing = 1 the address of the stamped requests' buffer [n, t_0, r_0, ...,
 * t_{n-1}, r_{n-1}, room for P[PAIRS] pairs in all], slots of command_acceleration,
 * corrective_request, corrective_force, corrective_request_time, tractor_acceleration,
 * operator_acceleration, corrective_acceleration, requested_acceleration], or [] while
 * a trace is written. The state, the acting request and the buffer are the slave's
 * (the buffer until it is full: Python then makes a larger one, so this kernel hands
 * every step back to Python from the one that would overflow it), P until its next
 * call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

/* P: the step's parameters, for the resolved step size P[H] */
enum {
    H, PHI00, PHI01, PHI10, PHI11, GAMMA0, GAMMA1, RATE_LIMIT, JUMP, LIMIT, BUDGET,
    DRIVEN_MASS, IDEAL, STAMPED, RESOLUTION, PAIRS, N_P
};

typedef struct {
    const double *P;
    double *x, *acting, *held; /* held: NULL unless time-stamped */
    int dead;                  /* the held buffer was full: every step is Python's */
    int32_t slot[8];           /* the four inputs, the four outputs (INPUTS, interface order) */
} Drive;

static void *drive_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer,
                          double h) {
    void *address[4];
    size_t n_addresses = answer->n == 12 ? 4 : 3;
    Drive *k = (answer->n == 11 || answer->n == 12) ? malloc(sizeof *k) : NULL;
    int ok = k != NULL &&
             mastsway_parse_kernel(fmu, answer, 0, n_addresses, address, 4, k->slot,
                                   K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, n_addresses + 4, 0, NULL, 4, k->slot + 4,
                                   K_ANY_OUTPUT);
    const double *P = ok ? address[0] : NULL;
    /* the parameters are for this step size, and the answer holds a buffer exactly when
     * the requests are time-stamped (an ideal drive never is) */
    ok = ok && P[H] == mastsway_resolved_step(h) && P[STAMPED] == (n_addresses == 4) &&
         !(P[STAMPED] != 0.0 && P[IDEAL] != 0.0) && (n_addresses == 3 || P[PAIRS] >= 1.0);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->P = P;
    k->x = address[1];
    k->acting = address[2];
    k->held = n_addresses == 4 ? address[3] : NULL;
    k->dead = 0;
    return k;
}

/* mastsway.manoeuvre.time_slack: resolution * max(1 s, |t|) */
static double slack(const double *P, double t) { return P[RESOLUTION] * fmax(1.0, fabs(t)); }

/* Python's min(max(x, -b), b) */
static double clip(double x, double b) {
    double y = -b > x ? -b : x;
    return b < y ? b : y;
}

/* DriveState.step for one row (a, a') with request r: 0 if a result is not finite. */
static int drive_row(const double *P, const double *row, double r, double *out) {
    double a = row[0], rate = row[1];
    double new_a = a * P[PHI00] + rate * P[PHI01] + r * P[GAMMA0];
    double new_rate = a * P[PHI10] + rate * P[PHI11] + r * P[GAMMA1];
    double rate_limit = P[RATE_LIMIT];
    if (rate_limit > 0.0) { /* a rate-limited drive moves at the limit */
        double low = a - P[JUMP], high = a + P[JUMP];
        double clipped = low > new_a ? low : new_a;
        clipped = high < clipped ? high : clipped;
        if (clipped != new_a) {
            new_rate = clipped > a ? rate_limit : clipped < a ? -rate_limit : 0.0;
            new_a = clipped;
        }
    }
    double limit = P[LIMIT];
    if (fabs(new_a) > limit) {
        new_a = new_a > 0.0 ? limit : -limit;
        new_rate = 0.0;
    }
    out[0] = new_a;
    out[1] = new_rate;
    return isfinite(new_a) && isfinite(new_rate);
}

/* The outputs (the slave's getters in the interface's order) for the state, the
 * command and the corrective request acting now. */
static void drive_outputs(const Drive *k, double *v, double command, double corrective) {
    const double *P = k->P;
    double total = command + clip(corrective, P[BUDGET]); /* DriveState.request */
    double delivered, operator;
    if (P[IDEAL] != 0.0) { /* the request at once, within the limit (TractionDrive._now) */
        delivered = clip(total, P[LIMIT]);
        operator = clip(command, P[LIMIT]);
    } else {
        delivered = k->x[0];
        operator = k->x[2];
    }
    v[k->slot[4]] = delivered;
    v[k->slot[5]] = operator;
    v[k->slot[6]] = delivered - operator;
    v[k->slot[7]] = total;
}

/* The step from t: with time-stamped requests, the request received noted
 * (StampedRequests.receive) and the one acting from t taken (at); the corrective request
 * the acting one (or the input) plus corrective_force / driven_mass; both responses
 * advanced (DriveState.step) unless the drive is ideal. Returns 0 without changing
 * anything when an input or a result is not finite, or the held buffer is full. */
static int drive_step(void *kernel, double *v, double t, double step_size) {
    (void)step_size; /* the resolved h is P[H] */
    Drive *k = kernel;
    const double *P = k->P;
    if (k->dead) return 0;
    double command = v[k->slot[0]], request = v[k->slot[1]], force = v[k->slot[2]],
           stamp = v[k->slot[3]];
    if (!(isfinite(command) && isfinite(request) && isfinite(force) && isfinite(stamp)))
        return 0;
    double acting = request;
    /* receive: 0 nothing, 1 the newest request's value replaced, 2 one appended; at:
     * `drop` older ones dropped. Worked out first, done once the step is sure. */
    int received = 0;
    size_t n = 0, drop = 0;
    double *b = k->held;
    if (b != NULL) {
        double held = b[0];
        if (!(held >= 1.0 && held <= P[PAIRS])) return 0; /* not the slave's: Python's */
        n = (size_t)held;
        double last = b[2 * n - 1];
        if (fabs(stamp - last) <= slack(P, last)) {
            received = 1;
        } else if (stamp > last) {
            if (n == (size_t)P[PAIRS]) { /* Python makes a larger buffer: not ours */
                k->dead = 1;
                return 0;
            }
            received = 2;
        }
        size_t m = n + (received == 2); /* pair n (if appended) is (stamp, request) */
        double reach = t + slack(P, t);
        size_t i = 0;
        while (i + 1 < m && (i + 1 == n ? stamp : b[1 + 2 * (i + 1)]) <= reach) i++;
        drop = i;
        acting = i == n || (received == 1 && i == n - 1) ? request : b[2 + 2 * i];
    }
    double corrective = acting + force / P[DRIVEN_MASS];
    if (!isfinite(corrective)) return 0;
    double row[4];
    if (P[IDEAL] == 0.0) {
        double total = command + clip(corrective, P[BUDGET]);
        if (!drive_row(P, k->x, total, row) || !drive_row(P, k->x + 2, command, row + 2))
            return 0;
    }
    if (b != NULL) { /* as receive and at do it */
        if (received == 1) {
            b[2 * n] = request;
        } else if (received == 2) {
            b[2 * n + 1] = stamp;
            b[2 * n + 2] = request;
            n++;
        }
        if (drop) {
            for (size_t j = 0; j < 2 * (n - drop); j++) b[1 + j] = b[1 + 2 * drop + j];
            n -= drop;
        }
        b[0] = (double)n;
        *k->acting = acting;
    }
    if (P[IDEAL] == 0.0)
        for (int j = 0; j < 4; j++) k->x[j] = row[j];
    drive_outputs(k, v, command, corrective);
    return 1;
}

/* The outputs for the inputs as they are now (the slave's _publish after a set):
 * requested_acceleration follows them, and with an ideal drive every output. */
static void drive_publish(void *kernel, double *v) {
    Drive *k = kernel;
    double acting = k->held != NULL ? *k->acting : v[k->slot[1]];
    drive_outputs(k, v, v[k->slot[0]], acting + v[k->slot[2]] / k->P[DRIVEN_MASS]);
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_drive_kernel",
    .kernel = drive_kernel,
    .step = drive_step,
    .publish = drive_publish,
    .drop = free,
};
