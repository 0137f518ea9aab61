// The one instantiation of each dynamic-size JacobiSVD the library uses (see jacobi_svd.hpp).
#include "linear_algebra/jacobi_svd.hpp"

template class Eigen::JacobiSVD<Eigen::Matrix3Xd>;
template class Eigen::JacobiSVD<Eigen::MatrixXd>;
