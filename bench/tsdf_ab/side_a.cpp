// Side A: the integrator of the revision run.sh was given, in namespace strata_a.
#include "api.h"
#define strata strata_a
#include "a/src/tsdf_integrate.cpp"
#include "a/src/tsdf_volume.cpp"
#if __has_include("a/src/tsdf_batch.cpp")  // the per-batch stages, since they have a file
#include "a/src/tsdf_batch.cpp"
#endif
#define AB_RUN RunA
#include "side.inc"
