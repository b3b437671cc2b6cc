// What every translation unit that talks to Python shares: pybind11 with the
// same type casters in each (an Eigen matrix or std::vector cast where
// eigen.h or stl.h is missing compiles, and fails at run time), its alias,
// and the array type of the logs written in place.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

namespace robust_ctrl_native {

namespace py = pybind11;

// written in place: must already be C-contiguous float64 and writeable
using LogArray = py::array_t<double, py::array::c_style>;

}  // namespace robust_ctrl_native
