// The view rays of a camera image, made while they are cast.
#include "rtsceres/rendering/camera_rays.hpp"

#include <cmath>
#include <cstddef>
#include <stdexcept>
#include <string>

#include "rendering/ray_packets.hpp"

namespace rtsceres {

CameraView CameraView::of(const KinematicModel& model, const std::string& tool, const double* controls) {
  const CameraIntrinsics& intrinsics = model.camera(tool);
  intrinsics.validate();
  const Eigen::Matrix4d pose = model.tool_pose(tool, controls);
  return {pose.block<3, 1>(0, 3), pose.topLeftCorner<3, 3>(), intrinsics};
}

void cast_pixel_rays(const SceneGeometry& scene, const CameraView& camera, int width, int height, double du,
                     double dv, const RayHitBuffers& out, double* axial, int threads) {
  if (width < 0 || height < 0)
    throw std::invalid_argument("cast_pixel_rays: the image size must be >= 0 pixels, got " + std::to_string(width) +
                                " x " + std::to_string(height));
  if (!(std::isfinite(du) && std::isfinite(dv)))
    throw std::invalid_argument("cast_pixel_rays: the sub-pixel offset must be finite");
  const auto w = static_cast<std::size_t>(width);
  const std::size_t count = w * static_cast<std::size_t>(height);
  const detail::PinholeRays pinhole(camera);
  if (pinhole.pinhole) {
    // No lens distortion: the ray by a few multiply-adds (the rays of render_grey, to the bit), the
    // axial cosine the z of (x, y, 1) normalised, 1 / |ray|.
    const auto rays = [&](std::size_t first, std::size_t n, double* o, double* d) {
      for (std::size_t k = 0; k < n; ++k) {
        const std::size_t i = first + k;
        const Eigen::Vector3d r = pinhole.direction(static_cast<double>(i % w) + du, static_cast<double>(i / w) + dv);
        Eigen::Map<Eigen::Vector3d>(o + 3 * k) = camera.centre;
        Eigen::Map<Eigen::Vector3d>(d + 3 * k) = r;
        if (axial) axial[i] = detail::inverse_length(r.data());
      }
    };
    cast_generated_rays(scene, count, rays, out, threads);
    return;
  }
  const auto rays = [&](std::size_t first, std::size_t n, double* o, double* d) {
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = first + k;
      const Eigen::Vector3d local = camera.intrinsics.ray(static_cast<double>(i % w) + du,
                                                          static_cast<double>(i / w) + dv);
      Eigen::Map<Eigen::Vector3d>(o + 3 * k) = camera.centre;
      Eigen::Map<Eigen::Vector3d>(d + 3 * k) = camera.rotation * local;
      if (axial) axial[i] = local.z();
    }
  };
  cast_generated_rays(scene, count, rays, out, threads);
}

}  // namespace rtsceres
