/*
 * The LumpedPlant's native step: the C of
 * mastsway_fmi.linear_plant.LinearPlantSlave.do_step, beside it (the plants' linear
 * step, linear_plant_step.h here, which the ContinuousPlant's table calls too;
 * fmu_src/fmi_runtime/native_model.h is the contract).
 */
#include "native_model.h"

#include "linear_plant_step.h"

const MastswayNativeStep mastsway_native_step = {
    .method = "_linear_kernel",
    .kernel = linear_kernel,
    .step = linear_step,
    .publish = linear_publish, /* an input set: y + D (u - u_step) */
    .drop = linear_drop,
};
