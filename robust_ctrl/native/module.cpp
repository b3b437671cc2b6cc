// The Python module robust_ctrl.native._stepper: bindings only. The physics is in
// body and stepper (.hpp, .cpp), the closed loop in loop, the law interface
// in law.hpp; the laws' twins beside their Python modules
// (robust_ctrl/controllers/*.hpp) are compiled in their own translation unit,
// which setup.py writes at build time (robust_ctrl_laws.cpp) and which
// registers them (law_registry) when the module loads.

#include <pthread.h>

#include "body.hpp"
#include "law.hpp"
#include "loop.hpp"
#include "motor.hpp"
#include "pybind.hpp"
#include "stepper.hpp"

using namespace robust_ctrl_native;

PYBIND11_MODULE(_stepper, m) {
  m.doc() = "Compiled fixed-step physics and closed loop for robust_ctrl (see robust_ctrl.native).";
  pthread_atfork(nullptr, nullptr, after_fork_in_child);
  std::vector<std::string> laws;
  for (const auto &entry : law_registry()) laws.push_back(entry.first);
  m.attr("JOINT_TYPES") = joint_types();
  m.attr("LAWS") = laws;
  m.def(
      "law_rows",
      [] {
        std::map<std::string, long long> rows;
        for (const auto &entry : law_registry()) rows[entry.first] = entry.second.rows;
        return rows;
      },
      "Run-instants each compiled law has computed in this process, by key.");
  m.def(
      "nominal_calls",
      [] {
        std::map<std::string, long long> calls;
        for (const auto &entry : law_registry()) calls[entry.first] = entry.second.nominal_calls;
        return calls;
      },
      "RNEA calls each compiled law has made on its nominal model in this process, by key.");
  py::class_<Body, std::shared_ptr<Body>>(m, "Body")
      .def(py::init<const std::vector<std::string> &, const std::vector<int> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &,
                    const std::vector<Vector3> &, const std::vector<double> &,
                    const std::vector<Vector3> &, const std::vector<Matrix3> &, const Vector3 &,
                    const Vector3 &, const Vector &>(),
           py::arg("kinds"), py::arg("parents"), py::arg("axes"), py::arg("rotations"),
           py::arg("translations"), py::arg("masses"), py::arg("levers"), py::arg("inertias"),
           py::arg("gravity_linear"), py::arg("gravity_angular"), py::arg("armature"))
      .def_property_readonly("nq", &Body::nq)
      .def_property_readonly("nv", &Body::nv)
      .def("aba", &Body::aba, py::arg("q"), py::arg("v"), py::arg("tau"))
      .def("time_aba", &Body::time_aba, py::arg("q"), py::arg("v"), py::arg("tau"),
           py::arg("repeats"), py::call_guard<py::gil_scoped_release>())
      .def("time_rnea", &Body::time_rnea, py::arg("q"), py::arg("v"), py::arg("a"),
           py::arg("repeats"), py::call_guard<py::gil_scoped_release>())
      .def("rnea", &Body::rnea, py::arg("Q"), py::arg("V"), py::arg("A"));
  py::class_<Motor, std::shared_ptr<Motor>>(m, "Motor")
      .def(py::init<const Vector &, const Vector &, const Vector &, const std::vector<int> &,
                    const std::vector<double> &, const std::vector<double> &, const Rows &,
                    const std::vector<double> &, const std::vector<double> &,
                    const std::vector<int> &, const Rows &, const Rows &, const Rows &>(),
           py::arg("lag"), py::arg("rate"), py::arg("resolution"), py::arg("whole"),
           py::arg("ends"), py::arg("weights"), py::arg("newer"), py::arg("offsets"),
           py::arg("lengths"), py::arg("piece"), py::arg("half"), py::arg("full"),
           py::arg("gain"))
      .def_property_readonly("depth", [](const Motor &motor) { return motor.depth; });
  py::class_<Stepper>(m, "Stepper")
      .def(py::init<const std::vector<std::shared_ptr<Body>> &, const Rows &, const Rows &,
                    const Vector &, const std::vector<int> &, bool, bool, bool, double, int, int,
                    LogArray, LogArray, LogArray, bool, double, double, int, const Rows &,
                    const Rows &, const std::vector<std::shared_ptr<Motor>> &, py::object>(),
           py::arg("bodies"), py::arg("viscous"), py::arg("coulomb"),
           py::arg("smoothing_velocity"), py::arg("plant_of_run"), py::arg("rk4"),
           py::arg("hold_sign"), py::arg("euclidean"), py::arg("step"), py::arg("substeps"),
           py::arg("threads"), py::arg("log_q").noconvert(), py::arg("log_dq").noconvert(),
           py::arg("log_tau").noconvert(), py::arg("auto_step") = false,
           py::arg("q_tolerance") = 1.0, py::arg("dq_tolerance") = 1.0,
           py::arg("max_substeps") = 1, py::arg("static_friction") = Rows(),
           py::arg("stribeck_velocity") = Rows(),
           py::arg("motors") = std::vector<std::shared_ptr<Motor>>{},
           py::arg("log_tau_applied") = py::none())
      .def_property_readonly("nq", &Stepper::nq)
      .def_property_readonly("auto_step", &Stepper::auto_step)
      .def("substep_totals", &Stepper::substep_totals, py::arg("run"))
      .def("aba_calls", &Stepper::aba_calls, py::arg("run"))
      .def_property_readonly("nv", &Stepper::nv)
      .def_property_readonly("threads", &Stepper::threads)
      .def_property_readonly("plants", &Stepper::plants)
      .def("advance", &Stepper::advance, py::arg("k"), py::arg("t"))
      .def("finish", &Stepper::finish, py::arg("k"));
  py::class_<Group, std::shared_ptr<Group>>(m, "Group");
  py::class_<LawGroup, Group, std::shared_ptr<LawGroup>>(m, "LawGroup")
      .def(py::init<const std::string &, const std::string &, const std::vector<int> &,
                    const std::vector<int> &, const py::dict &, py::object, py::object,
                    py::object, const py::dict &>(),
           py::arg("kind"), py::arg("switching"), py::arg("runs"), py::arg("slots"),
           py::arg("gains"), py::arg("state"), py::arg("state_log"), py::arg("nominal"),
           py::arg("flags"));
  py::class_<CallbackGroup, Group, std::shared_ptr<CallbackGroup>>(m, "CallbackGroup")
      .def(py::init<py::function>(), py::arg("compute"));
  py::class_<ControlLoop>(m, "ControlLoop")
      .def(py::init<Stepper &, std::vector<std::shared_ptr<Group>>, py::object, double, double,
                    Eigen::Index, py::object, py::object, py::object, py::object, py::object>(),
           py::arg("stepper"), py::arg("groups"), py::arg("limits"), py::arg("speed"),
           py::arg("period"), py::arg("instants"), py::arg("measure") = py::none(),
           py::arg("seen_q") = py::none(), py::arg("seen_dq") = py::none(),
           py::arg("seen_reference") = py::none(), py::arg("errors") = py::none(),
           py::keep_alive<1, 2>())
      .def("run", &ControlLoop::run, py::arg("j0"), py::arg("j1"), py::arg("base"),
           py::arg("q_ref"), py::arg("dq_ref"), py::arg("ddq_ref"));
}
