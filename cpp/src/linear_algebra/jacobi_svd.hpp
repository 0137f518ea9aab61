// Internal: the dynamic-size Eigen::JacobiSVD decompositions of the library, compiled once in
// jacobi_svd.cpp. Each of them costs the compiler 20-40 s (the QR preconditioners of both
// shapes, the two-sided Jacobi sweeps); declared here as instantiated elsewhere, a source that
// decomposes (plane and circle fits, Kabsch, the refinement's diagnostics) compiles in seconds.
// Include this header instead of <Eigen/SVD> wherever one of these types is used.
#pragma once

#include <Eigen/SVD>

extern template class Eigen::JacobiSVD<Eigen::Matrix3Xd>;
extern template class Eigen::JacobiSVD<Eigen::MatrixXd>;
