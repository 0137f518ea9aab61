// The shading table and lighting of a grey image as Python passes them (rendering.py
// `_grey_table`, `_lighting_terms`), converted for the C++ shading; shared by accumulate_grey and
// RayScene.render_grey.
#pragma once

#include <vector>

#include <pybind11/pybind11.h>

#include "rtsceres/rendering/shading.hpp"

namespace rtsceres::python {

/// One SurfaceShading per item of `surfaces`: ("uniform", albedo), ("image", albedo, texels float64
/// (H, W) C-ordered) or ("checker", albedo, columns, rows, dark, light). The texel arrays are
/// appended to `keep` (the table points into them).
std::vector<SurfaceShading> to_shading_table(const pybind11::handle& surfaces, std::vector<pybind11::object>& keep);

/// (ambient, sun, (sx, sy, sz), headlight, headlight_distance or None) into `terms`; false for None (unlit).
bool to_lighting_terms(const pybind11::object& lighting, LightingTerms& terms);

}  // namespace rtsceres::python
