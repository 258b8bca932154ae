// scipy.ndimage.gaussian_filter1d along time, the smoothing HumanML3D applies to the
// facing direction.
#pragma once
#include <Eigen/Core>
#include <vector>

namespace ms::motion {

// gaussian_filter1d(x, sigma, axis=0, mode='nearest', truncate=truncate) on a sequence
// of 3-vectors: a normalised Gaussian kernel of radius int(truncate * sigma + 0.5),
// with the sequence extended by repeating its first and last values.
std::vector<Eigen::Vector3d> gaussian_filter_nearest(const std::vector<Eigen::Vector3d>& sequence,
                                                     double sigma, double truncate = 4.0);

}  // namespace ms::motion
