#include "src/motion/gaussian_filter.h"

#include <algorithm>
#include <cmath>

namespace ms::motion {

std::vector<Eigen::Vector3d> gaussian_filter_nearest(const std::vector<Eigen::Vector3d>& sequence,
                                                     double sigma, double truncate) {
  const int radius = static_cast<int>(truncate * sigma + 0.5);
  std::vector<double> kernel(2 * radius + 1);
  double total = 0;
  for (int k = -radius; k <= radius; ++k) total += kernel[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
  for (double& w : kernel) w /= total;

  const int n = static_cast<int>(sequence.size());
  std::vector<Eigen::Vector3d> smoothed(n, Eigen::Vector3d::Zero());
  for (int i = 0; i < n; ++i)
    for (int k = -radius; k <= radius; ++k)
      smoothed[i] += kernel[k + radius] * sequence[std::clamp(i + k, 0, n - 1)];
  return smoothed;
}

}  // namespace ms::motion
