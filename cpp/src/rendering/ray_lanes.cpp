// Which variant of the lane kernels this CPU runs (ray_lanes.hpp).
#include "rendering/ray_lanes.hpp"

namespace rtsceres::detail {

const LaneKernels& selected_lane_kernels() {
#if defined(RTSCERES_X86_KERNELS)
  // __builtin_cpu_supports also checks that the OS saves the 256-bit registers (XCR0).
  static const LaneKernels& chosen = __builtin_cpu_supports("avx2") ? avx2_lane_kernels() : kGenericLaneKernels;
  return chosen;
#else
  return kGenericLaneKernels;
#endif
}

}  // namespace rtsceres::detail
