// Side B: the working tree's integrator.
#include "api.h"
#include "b/src/tsdf_integrate.cpp"
#include "b/src/tsdf_volume.cpp"
#define AB_RUN RunB
#include "side.inc"
