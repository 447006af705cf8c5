// Side B: the working tree's integrator.
#include "api.h"
#include "b/src/tsdf_integrate.cpp"
#include "b/src/tsdf_volume.cpp"
#if __has_include("b/src/tsdf_batch.cpp")  // the per-batch stages, since they have a file
#include "b/src/tsdf_batch.cpp"
#endif
#define AB_RUN RunB
#include "side.inc"
