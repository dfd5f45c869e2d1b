/*
 * The ProofMassActuator's native step (fmu_src/fmi_runtime/native_model.h is the
 * contract): the C of mastsway_proof_mass.ProofMassActuator.do_step and its output
 * getters, and of mastsway.proof_mass.StrokeIntegrator (step, _advance, force,
 * tip_force) and foh_maps, the same operations in the same order (README.md here,
 * "Native step"): the unsaturated law over the step, the 16 substeps with the force
 * held when it saturates, the end stops' bisection, impacts and contact.
 *
 * The slave's `_stroke_kernel(h)` answers [address of P, length of P, addresses of
 * the stroke (2), the contact (1: +1, -1, 0), the impact count (1) and the input
 * rates (3), slots of tip_acceleration, deflection, deflection_rate, tip_force,
 * stroke, stroke_rate, generator_force, end_stop_impacts (an Integer output, held as
 * a double)], or [] while a trace is written. P is
 * [h, m_p, k_p, c_p, the feedback row (4), F_max, L, e, the linear system's A (4,
 * by rows) and B (2 x 3), the held system's A (4) and B (2 x 2), the linear maps over
 * h (Phi 4, Gamma0 2 x 3, Gamma1 2 x 3), the held maps over h / 16 (Phi 4, Gamma0
 * 2 x 2, Gamma1 2 x 2), NaN where they overflow]; the kernel makes those maps itself
 * and declines if they are not P's to the bit. The arrays are the slave's for the
 * instance's life, P until its next call.
 */
#include "native_model.h"

#include <math.h>
#include <stdlib.h>

enum { N_PARAMETERS = 57, LINEAR = 0, HELD = 1, SUBSTEPS = 16, MAX_IMPACTS = 16 };
/* foh_maps: Taylor terms of phi_2 and the largest 1-norm of the scaled matrix */
#define FOH_TERMS 14
#define FOH_NORM 0.5

typedef struct {
    double a[4];    /* A by rows */
    double b[2][3]; /* B's rows, m columns */
    int m;
} System;

typedef struct {
    double phi[4], g0[2][3], g1[2][3];
} Maps;

typedef struct {
    double *x, *locked, *impacts, *rates;
    /* tip_acceleration, deflection, deflection_rate, tip_force, stroke, stroke_rate,
     * generator_force, end_stop_impacts (an Integer output: the count as a double) */
    int32_t slot[8];
    double h, m, k, c, fb[4], limit, L, e;
    System system[2]; /* LINEAR: inputs (a_tip, y, y'); HELD: (a_tip, F_g) */
    Maps cached[2];   /* over h and h / 16: StrokeIntegrator.maps */
    double cached_tau[2];
    int cached_ok[2];
} Stroke;

/* The contact and the impact count during a step, committed at its end. */
typedef struct {
    double locked, impacts;
} Contact;

/* _mul2: p q of 2 x 2 matrices by rows. */
static void mul2(const double *p, const double *q, double *out) {
    double r0 = p[0] * q[0] + p[1] * q[2], r1 = p[0] * q[1] + p[1] * q[3];
    double r2 = p[2] * q[0] + p[3] * q[2], r3 = p[2] * q[1] + p[3] * q[3];
    out[0] = r0;
    out[1] = r1;
    out[2] = r2;
    out[3] = r3;
}

/* foh_maps: Phi = e^X, Gamma0 = tau phi_1(X) B, Gamma1 = tau^2 phi_2(X) B, X = A tau,
 * by scaling and squaring. Returns 0 where Python raises ParameterError. */
static int foh_maps(const System *s, double tau, Maps *out) {
    double x[4], y[4], phi0[4], phi1[4], phi2[4], p[4], c[FOH_TERMS + 1];
    for (int i = 0; i < 4; i++) x[i] = s->a[i] * tau;
    double n0 = fabs(x[0]) + fabs(x[2]), n1 = fabs(x[1]) + fabs(x[3]);
    double norm = n1 > n0 ? n1 : n0; /* Python's max(n0, n1) */
    if (!isfinite(norm)) return 0;
    int squarings = 0;
    while (norm > FOH_NORM) {
        norm *= 0.5;
        squarings++;
    }
    double scale = ldexp(1.0, -squarings);
    for (int i = 0; i < 4; i++) y[i] = x[i] * scale;
    c[0] = 0.5; /* 1 / (j + 2)! */
    for (int j = 1; j <= FOH_TERMS; j++) c[j] = c[j - 1] / (double)(j + 2);
    phi2[0] = phi2[3] = c[FOH_TERMS];
    phi2[1] = phi2[2] = 0.0;
    for (int j = FOH_TERMS - 1; j >= 0; j--) {
        mul2(y, phi2, p);
        phi2[0] = p[0] + c[j];
        phi2[1] = p[1];
        phi2[2] = p[2];
        phi2[3] = p[3] + c[j];
    }
    mul2(y, phi2, p);
    phi1[0] = p[0] + 1.0;
    phi1[1] = p[1];
    phi1[2] = p[2];
    phi1[3] = p[3] + 1.0;
    mul2(y, phi1, p);
    phi0[0] = p[0] + 1.0;
    phi0[1] = p[1];
    phi0[2] = p[2];
    phi0[3] = p[3] + 1.0;
    for (int r = 0; r < squarings; r++) {
        mul2(phi1, phi1, p);
        for (int i = 0; i < 4; i++) phi2[i] = (p[i] + 2.0 * phi2[i]) * 0.25;
        mul2(phi0, phi1, p);
        for (int i = 0; i < 4; i++) phi1[i] = (p[i] + phi1[i]) * 0.5;
        mul2(phi0, phi0, phi0);
    }
    double t2 = tau * tau, w1[4], w2[4];
    for (int i = 0; i < 4; i++) {
        w1[i] = phi1[i] * tau;
        w2[i] = phi2[i] * t2;
    }
    int finite = 1;
    for (int i = 0; i < 4; i++) {
        out->phi[i] = phi0[i];
        finite &= isfinite(phi0[i]) != 0;
    }
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < s->m; j++) {
            out->g0[i][j] = w1[2 * i] * s->b[0][j] + w1[2 * i + 1] * s->b[1][j];
            out->g1[i][j] = w2[2 * i] * s->b[0][j] + w2[2 * i + 1] * s->b[1][j];
            finite &= isfinite(out->g0[i][j]) && isfinite(out->g1[i][j]);
        }
    return finite;
}

/* _apply: Phi x + Gamma0 u0 + Gamma1 u1, each product summed from its first column. */
static void apply(const Maps *maps, int m, const double *x, const double *u0,
                  const double *u1, double *out) {
    double r[2];
    for (int i = 0; i < 2; i++) {
        double free_motion = maps->phi[2 * i] * x[0] + maps->phi[2 * i + 1] * x[1];
        double held = maps->g0[i][0] * u0[0], ramp = maps->g1[i][0] * u1[0];
        for (int j = 1; j < m; j++) {
            held += maps->g0[i][j] * u0[j];
            ramp += maps->g1[i][j] * u1[j];
        }
        r[i] = free_motion + held + ramp;
    }
    out[0] = r[0];
    out[1] = r[1];
}

/* StrokeIntegrator._propagate: the maps over h and h / 16 are the kernel's (the same
 * numbers as foh_maps makes again). Returns 0 where they overflow. */
static int propagate(const Stroke *k, int system, const double *x, const double *u0,
                     const double *u1, double tau, double *out) {
    Maps fresh;
    const Maps *maps = &fresh;
    if (tau == k->cached_tau[system]) {
        if (!k->cached_ok[system]) return 0;
        maps = &k->cached[system];
    } else if (!foh_maps(&k->system[system], tau, &fresh)) {
        return 0;
    }
    apply(maps, k->system[system].m, x, u0, u1, out);
    return 1;
}

/* StrokeIntegrator.raw_force and force (Python's min and max). */
static double raw_force(const Stroke *k, double s, double s_rate, double y, double y_rate) {
    return k->fb[0] * y + k->fb[1] * y_rate + k->fb[2] * s + k->fb[3] * s_rate;
}

static double clamped_force(const Stroke *k, double s, double s_rate, double y,
                            double y_rate) {
    double raw = raw_force(k, s, s_rate, y, y_rate);
    double low = -k->limit > raw ? -k->limit : raw;
    return k->limit < low ? k->limit : low;
}

/* StrokeIntegrator._advance: free motion under `system` for h from x (inputs u0 + u1 t;
 * with the force held, F_g = f_g), with end stops, into out. Returns 0 where Python
 * raises ParameterError (a map overflows). */
static int advance(const Stroke *k, Contact *contact, int system, const double *x0,
                   const double *u0_start, const double *u1, double h, double full_step,
                   int held, double f_g, double *out) {
    int m = k->system[system].m;
    double L = k->L, remaining = h, x[2] = {x0[0], x0[1]}, u0[3];
    for (int j = 0; j < m; j++) u0[j] = u0_start[j];
    for (int impact = 0; impact < MAX_IMPACTS; impact++) {
        if (contact->locked != 0.0) {
            double s_stop = contact->locked * L;
            double a_tip = u0[0];
            double force = held ? f_g : clamped_force(k, s_stop, 0.0, u0[1], u0[2]);
            /* stop_reaction: stay on the stop while it pushes */
            if (contact->locked * (k->m * a_tip + k->k * s_stop + force) <= 0.0) {
                out[0] = s_stop;
                out[1] = 0.0;
                return 1;
            }
            contact->locked = 0.0;
        }
        double end[2];
        if (!propagate(k, system, x, u0, u1, remaining, end)) return 0;
        if (fabs(end[0]) <= L) {
            out[0] = end[0];
            out[1] = end[1];
            return 1;
        }
        /* the first crossing of |s| = L within (0, remaining] */
        double side = end[0] > 0 ? 1.0 : -1.0, lo = 0.0, hi = remaining, at[2];
        for (int i = 0; i < 60; i++) {
            double mid = 0.5 * (lo + hi);
            if (!propagate(k, system, x, u0, u1, mid, at)) return 0;
            if (side * at[0] > L)
                hi = mid;
            else
                lo = mid;
            if (hi - lo <= 1e-12 * full_step) break;
        }
        if (!propagate(k, system, x, u0, u1, hi, at)) return 0;
        contact->impacts += 1.0;
        double rebound = -k->e * at[1];
        x[0] = side * L;
        x[1] = rebound;
        for (int j = 0; j < m; j++) u0[j] = u0[j] + u1[j] * hi;
        remaining -= hi;
        if (side * rebound >= 0.0) contact->locked = side;
        if (remaining <= 1e-12 * full_step) {
            out[0] = side * L;
            out[1] = contact->locked == 0.0 ? x[1] : 0.0;
            return 1;
        }
    }
    /* too many impacts in one step (chatter): rest on the stop */
    contact->locked = x[0] < 0.0 ? -1.0 : 1.0;
    out[0] = contact->locked * L;
    out[1] = 0.0;
    return 1;
}

/* The outputs for the state and the inputs as they are now (the slave's getters:
 * tip_force, stroke, stroke_rate, generator_force, 0 where it is not finite). */
static void stroke_publish(void *kernel, double *v) {
    Stroke *k = kernel;
    double a_tip = v[k->slot[0]], y = v[k->slot[1]], y_rate = v[k->slot[2]];
    double s = k->x[0], s_rate = k->x[1], locked = *k->locked;
    v[k->slot[3]] = locked != 0.0 ? -k->m * a_tip
                                  : k->k * s + k->c * s_rate +
                                        clamped_force(k, s, s_rate, y, y_rate);
    v[k->slot[4]] = s;
    v[k->slot[5]] = s_rate;
    double g = locked != 0.0 ? clamped_force(k, locked * k->L, 0.0, y, y_rate)
                             : clamped_force(k, s, s_rate, y, y_rate);
    v[k->slot[6]] = isfinite(g) ? g : 0.0;
    v[k->slot[7]] = *k->impacts;
}

/* ProofMassActuator.do_step with StrokeIntegrator.step. Returns 0 without changing
 * anything when an input or the result is not finite, or a map overflows in the
 * substeps (Python's step then refuses it with its message). */
static int stroke_step(void *kernel, double *v, double t, double step_size) {
    (void)t;
    (void)step_size; /* the resolved h is the kernel's */
    Stroke *k = kernel;
    double h = k->h, limit = k->limit;
    double u0[3], u1[3], x[2] = {k->x[0], k->x[1]}, end[2];
    for (int i = 0; i < 3; i++) {
        u0[i] = v[k->slot[i]];
        if (!isfinite(u0[i])) return 0;
        u1[i] = k->rates[i];
    }
    Contact contact = {*k->locked, *k->impacts};
    int done = 0;
    if (contact.locked == 0.0 && fabs(raw_force(k, x[0], x[1], u0[1], u0[2])) <= limit) {
        Contact saved = contact;
        int ok = advance(k, &contact, LINEAR, x, u0, u1, h, h, 0, 0.0, end);
        double u_end[3];
        for (int i = 0; i < 3; i++) u_end[i] = u0[i] + u1[i] * h;
        if (ok && (contact.locked != 0.0 ||
                   fabs(raw_force(k, end[0], end[1], u_end[1], u_end[2])) <= limit))
            done = 1;
        else
            contact = saved; /* the force saturates within the step: redo */
    }
    if (!done) {
        double sub = h / SUBSTEPS;
        for (int i = 0; i < SUBSTEPS; i++) {
            double u[3], held0[2], held1[2];
            for (int j = 0; j < 3; j++) u[j] = u0[j] + u1[j] * ((double)i * sub);
            double f_g = clamped_force(k, x[0], x[1], u[1], u[2]);
            held0[0] = u[0];
            held0[1] = f_g;
            held1[0] = u1[0];
            held1[1] = 0.0;
            if (!advance(k, &contact, HELD, x, held0, held1, sub, h, 1, f_g, x)) return 0;
        }
        end[0] = x[0];
        end[1] = x[1];
    }
    if (!isfinite(end[0]) || !isfinite(end[1])) return 0;
    k->x[0] = end[0];
    k->x[1] = end[1];
    *k->locked = contact.locked;
    *k->impacts = contact.impacts;
    int ramped = u1[0] != 0.0 || u1[1] != 0.0 || u1[2] != 0.0;
    for (int i = 0; i < 3; i++) k->rates[i] = 0.0; /* _take_input_rates */
    if (ramped) /* advance_ramped_inputs: each input set once, as the properties count */
        for (int i = 0; i < 3; i++) {
            v[k->slot[i]] = u0[i] + u1[i] * h;
            v[0] += 1.0;
        }
    stroke_publish(k, v);
    return 1;
}

static int same_maps(const Maps *a, const double *p, int m) {
    int same = 1;
    for (int i = 0; i < 4; i++) same &= a->phi[i] == p[i];
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < m; j++)
            same &= a->g0[i][j] == p[4 + i * m + j] && a->g1[i][j] == p[4 + 2 * m + i * m + j];
    return same;
}

static int all_nan(const double *p, int n) {
    int nan = 1;
    for (int i = 0; i < n; i++) nan &= isnan(p[i]) != 0;
    return nan;
}

static void *stroke_kernel(const MastswayInstance *fmu, const MastswayAnswer *answer, double h) {
    void *parameters[1], *arrays[4];
    Stroke *k = answer->n == 14 && answer->item[1] == N_PARAMETERS ? malloc(sizeof *k) : NULL;
    int ok = k != NULL && mastsway_parse_kernel(fmu, answer, 0, 1, parameters, 0, NULL, 0) &&
             mastsway_parse_kernel(fmu, answer, 2, 4, arrays, 3, k->slot, K_ANY_INPUT) &&
             mastsway_parse_kernel(fmu, answer, 9, 0, NULL, 4, k->slot + 3, K_ANY_OUTPUT) &&
             mastsway_parse_kernel(fmu, answer, 13, 0, NULL, 1, k->slot + 7,
                                   K_ANY_OUTPUT | K_INTEGER);
    const double *P = ok ? parameters[0] : NULL;
    /* the parameters are for this step size */
    ok = ok && P[0] == mastsway_resolved_step(h);
    if (!ok) {
        free(k);
        return NULL;
    }
    k->x = arrays[0];
    k->locked = arrays[1];
    k->impacts = arrays[2];
    k->rates = arrays[3];
    k->h = P[0];
    k->m = P[1];
    k->k = P[2];
    k->c = P[3];
    for (int i = 0; i < 4; i++) k->fb[i] = P[4 + i];
    k->limit = P[8];
    k->L = P[9];
    k->e = P[10];
    const double *p = P + 11;
    for (int s = LINEAR; s <= HELD; s++) {
        int m = s == LINEAR ? 3 : 2;
        k->system[s].m = m;
        for (int i = 0; i < 4; i++) k->system[s].a[i] = *p++;
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < m; j++) k->system[s].b[i][j] = *p++;
    }
    for (int s = LINEAR; s <= HELD; s++) {
        int m = k->system[s].m;
        k->cached_tau[s] = s == LINEAR ? k->h : k->h / SUBSTEPS;
        k->cached_ok[s] = foh_maps(&k->system[s], k->cached_tau[s], &k->cached[s]);
        /* the slave's maps, which its Python step uses: the same numbers, or both
         * overflow */
        ok = ok && (k->cached_ok[s] ? same_maps(&k->cached[s], p, m) : all_nan(p, 4 + 4 * m));
        p += 4 + 4 * m;
    }
    if (!ok) {
        mastsway_native_log(fmu, MASTSWAY_WARNING,
                            "the proof mass's native step makes other maps than its Python "
                            "step: every step stays in Python");
        free(k);
        return NULL;
    }
    return k;
}

const MastswayNativeStep mastsway_native_step = {
    .method = "_stroke_kernel",
    .kernel = stroke_kernel,
    .step = stroke_step,
    .publish = stroke_publish,
    .drop = free,
};
