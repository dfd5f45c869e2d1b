/*
 * The contract between the FMI runtime and a model's native step (README.md here,
 * "A model's native step").
 *
 * A model may have its fmi2DoStep done in C, without Python, once the slave has
 * handed over the numbers and the addresses of the arrays the step reads and writes.
 * Its C file (fmu_src/<model>/native_<model>.c, named in its FmuSource's `native`)
 * includes this header only and defines the one table
 *
 *     const MastswayNativeStep mastsway_native_step = {...};
 *
 * which the build links into that FMU's binary alone. The runtime calls nothing but
 * that table; an FMU without native code has none (the runtime's reference to it is
 * weak) and every step is Python's.
 *
 * The sequence, for an instance with a value buffer (mastsway_fmi.base):
 *  1. After a step in Python at a step size h it has not asked about, the runtime
 *     calls the slave's `method(h)` (a Python method of the slave). Its answer is a
 *     list of Python ints (addresses of float64 arrays the slave keeps alive, counts,
 *     value-buffer slots), or [] to decline (while a trace is written, say).
 *  2. The runtime reads the answer into integers and passes them to `kernel`, which
 *     checks them (mastsway_parse_kernel) and returns what its step needs, allocated
 *     by it, or NULL to decline. Asked once per h: a decline holds until the kernel
 *     is dropped.
 *  3. From then on every fmi2DoStep at a step size that resolves as h does
 *     (mastsway_resolved_step) calls `step`. It returns 1 when it did the step: the
 *     state moved and every output it computes written to its slot; or 0 having
 *     changed nothing (an input or a result not finite): the runtime then hands the
 *     step to Python, whose step refuses it with its message.
 *  4. After an input that an output depends on directly was set (fmi2SetReal), the
 *     first fmi2GetReal calls `publish` if there is one (NULL: the slave's Python
 *     `_publish` does it), so the outputs follow the inputs without Python.
 *  5. Another step size, fmi2SetFMUstate (the restore rebuilds the slave's arrays),
 *     fmi2Reset and fmi2FreeInstance call `drop`; the next step is Python's, and asks
 *     again.
 * Outputs the step leaves alone (slot kind K_LAZY) are published by the slave's Python
 * `_publish_lazy` when one is read.
 *
 * A native step must give the numbers of the slave's Python step to the bit: the same
 * operations in the same order (the build compiles with -ffp-contract=off: no fused
 * multiply-add), checked by tests/test_native_step.py and tests/test_value_buffer.py.
 */
#ifndef MASTSWAY_NATIVE_MODEL_H
#define MASTSWAY_NATIVE_MODEL_H

#include <stddef.h>
#include <stdint.h>

/* The kind bits of a value-buffer slot (mastsway_fmi.base.MastswaySlave._value_buffer). */
enum {
    K_INPUT = 1,     /* an input */
    K_FEEDS = 2,     /* an input an output depends on directly */
    K_OUTPUT = 4,    /* an output */
    K_FED = 8,       /* an output that depends directly on an input */
    K_LAZY = 16,     /* (with an output bit) an output only Python publishes */
    K_CONST = 32,    /* a Real parameter or calculated parameter */
    K_KEPT = 64,     /* a non-Real parameter: no slot */
    K_INTEGER = 128, /* (with an output bit) an Integer output: its value as a double */
    K_OPTIONAL = 256 /* for mastsway_parse_kernel: a slot may also be -1 (none) */
};
#define K_ANY_INPUT (K_INPUT | K_FEEDS)
#define K_ANY_OUTPUT (K_OUTPUT | K_FED)

/* Everything here is private to the FMU's binary (never exported, whatever the
 * compiler's default visibility): only the fmi2 functions are. */
#define MASTSWAY_NATIVE_API __attribute__((visibility("hidden")))

/* fmi2Status, for mastsway_native_log. */
enum { MASTSWAY_OK = 0, MASTSWAY_WARNING = 1, MASTSWAY_ERROR = 3 };

/* The FMU instance, as the runtime holds it (opaque here). */
typedef struct MastswayInstance MastswayInstance;

/* The slave's answer to its kernel method, read into integers: item[0 .. n). */
typedef struct {
    const intptr_t *item;
    size_t n;
} MastswayAnswer;

/* What a model's native step gives the runtime. */
typedef struct {
    /* The slave's Python method asked for the kernel ("_<something>_kernel"). */
    const char *method;
    /* The kernel for step size h from the slave's answer (at least one item), or
     * NULL to decline. The values it points to are the slave's. */
    void *(*kernel)(const MastswayInstance *fmu, const MastswayAnswer *answer, double h);
    /* The step from t to t + h (h resolves as the kernel's): 1 done, 0 nothing
     * changed and Python steps instead. `values` is the value buffer. */
    int (*step)(void *kernel, double *values, double t, double h);
    /* The outputs for the inputs as they are now, after an input was set; NULL: the
     * slave's Python publishes them. */
    void (*publish)(void *kernel, double *values);
    /* Free what `kernel` returned. */
    void (*drop)(void *kernel);
} MastswayNativeStep;

/* The model's table: defined by at most one C file of an FMU. */
extern MASTSWAY_NATIVE_API const MastswayNativeStep mastsway_native_step;

/* ---- what the runtime offers a model -------------------------------------- */

/* Whether `slot` is the value-buffer slot of a variable with one of the `kinds` bits. */
MASTSWAY_NATIVE_API int mastsway_slot_has(const MastswayInstance *fmu, long slot, int kinds);

/* The one reader of a kernel answer: from item `first` on, `n_addresses` addresses
 * (none may be 0) into `addresses`, then `n_slots` slots into `slots`, each the slot
 * of a variable with one of the `kinds` bits (with K_OPTIONAL, -1 too). Returns 1
 * if the answer holds them all and every one is valid, else 0. */
MASTSWAY_NATIVE_API int mastsway_parse_kernel(const MastswayInstance *fmu,
                                              const MastswayAnswer *answer, size_t first,
                                              size_t n_addresses, void **addresses,
                                              size_t n_slots, int32_t *slots, int kinds);

/* h to 10 significant digits, correctly rounded: mastsway_fmi.resolved_step, the step
 * size the slaves build their maps for. */
MASTSWAY_NATIVE_API double mastsway_resolved_step(double h);

/* A message to the host's logger (below MASTSWAY_WARNING only with logging on). */
MASTSWAY_NATIVE_API void mastsway_native_log(const MastswayInstance *fmu, int status,
                                             const char *format, ...)
    __attribute__((format(printf, 3, 4)));

#endif
