// bench/tsdf_ab: two builds of the TSDF integrator in one process (see run.sh).
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <vector>

struct AbScan {
  Eigen::Vector3d origin;
  std::vector<Eigen::Vector3f> points;
  double beam = 0;  // beam width (rad); 0: the ray model
};

struct AbResult {
  uint64_t hash = 0;  // every batch's stats and change set, then every leaf of both grids
  uint64_t voxels = 0, rays = 0, updates = 0, carved = 0, removed = 0;
  double seconds = 0;  // in IntegrateRays
};

// Integrates the batches in turn with the carve band `band` (m).
AbResult RunA(const std::vector<std::vector<AbScan>>& batches, double band);
AbResult RunB(const std::vector<std::vector<AbScan>>& batches, double band);
