// Input validation shared by the whole library.
//
// Errors a caller can cause throw std::invalid_argument (Python: ValueError) with a message
// that says what was wrong and what to do. Internal invariants use assertions instead.
#pragma once

#include <stdexcept>
#include <string>

#include <Eigen/Core>

namespace rtsceres {

/// Throws std::invalid_argument(message) unless `condition` holds.
inline void require(bool condition, const std::string& message) {
  if (!condition) throw std::invalid_argument(message);
}

/// Throws unless every coefficient of `m` is finite; `what` names the argument in the message.
template <typename Derived>
void require_finite(const Eigen::DenseBase<Derived>& m, const std::string& what) {
  require(m.allFinite(), what + " contains NaN or Inf; pass finite values");
}

}  // namespace rtsceres
