// Which variant of the lane refinement this CPU runs (lane_refinement.hpp).
#include "rendering/lane_refinement.hpp"

namespace rtsceres::detail {

LaneRefinement selected_lane_refinement() {
#if defined(RTSCERES_X86_KERNELS)
  // __builtin_cpu_supports also checks that the OS saves the 256-bit registers (XCR0).
  static const LaneRefinement chosen = __builtin_cpu_supports("avx2") ? refine_lanes_avx2 : refine_lanes_generic;
  return chosen;
#else
  return refine_lanes_generic;
#endif
}

}  // namespace rtsceres::detail
