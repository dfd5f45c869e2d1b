/*
 * The sensors' noise in C: numpy's PCG64 by its raw outputs and the polar method of
 * mastsway.sensors.normal_pair, the same operations in the same order, so that a
 * native step draws the Python step's numbers to the bit. Included by the native
 * steps that draw noise (the Accelerometer's, the ReachRam's stroke sensor); the
 * generator's state is the slave's NoiseGenerator.words, uint64 [state high, state
 * low, increment high, increment low].
 */
#ifndef MASTSWAY_NORMAL_PAIR_H
#define MASTSWAY_NORMAL_PAIR_H

#include <math.h>
#include <stdint.h>

__extension__ typedef unsigned __int128 mastsway_u128;

/* PCG64 (XSL-RR 128/64): the LCG step s <- s a + c mod 2^128, then the output
 * rotr64(high(s) xor low(s), high(s) >> 58): numpy's random_raw. */
static inline uint64_t pcg64_next(mastsway_u128 *state, mastsway_u128 increment) {
    const mastsway_u128 multiplier =
        ((mastsway_u128)0x2360ED051FC65DA4ULL << 64) | 0x4385DF649FCCF645ULL;
    *state = *state * multiplier + increment;
    uint64_t high = (uint64_t)(*state >> 64), x = high ^ (uint64_t)*state;
    unsigned rotation = (unsigned)(high >> 58);
    return (x >> rotation) | (x << ((64u - rotation) & 63u));
}

/* uniform_deviate: floor(r / 2^11) 2^-52 - 1, on [-1, 1) */
static inline double uniform_deviate(uint64_t raw) {
    return (double)(raw >> 11) * 0x1p-52 - 1.0;
}

/* normal_pair: Marsaglia's polar method, two outputs a try, taken if 0 < s < 1 */
static inline void normal_pair(mastsway_u128 *state, mastsway_u128 increment, double *w,
                               double *v) {
    for (;;) { /* taken with probability pi / 4 at each try */
        double x = uniform_deviate(pcg64_next(state, increment));
        double y = uniform_deviate(pcg64_next(state, increment));
        double s = x * x + y * y;
        if (0.0 < s && s < 1.0) {
            double f = sqrt(-2.0 * log(s) / s);
            *w = x * f;
            *v = y * f;
            return;
        }
    }
}

/* The generator's words as its 128-bit state and increment, and back. */
static inline void noise_load(const uint64_t *words, mastsway_u128 *state,
                              mastsway_u128 *increment) {
    *state = ((mastsway_u128)words[0] << 64) | words[1];
    *increment = ((mastsway_u128)words[2] << 64) | words[3];
}

static inline void noise_keep(uint64_t *words, mastsway_u128 state) {
    words[0] = (uint64_t)(state >> 64);
    words[1] = (uint64_t)state;
}

#endif
