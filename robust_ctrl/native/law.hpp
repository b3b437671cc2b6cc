// The compiled twin of a control law: the interface every law implements,
// and the registry the loop builds laws from by name.
//
// A law's twin sits beside its Python module (robust_ctrl/controllers/<law>.hpp)
// and repeats its numpy batch (LawBatch.compute / advance) operation for
// operation, so that a run is the Python loop's to the last bit (a test holds
// them together; tanh switching: to 1e-12, libm's tanh against numpy's).
// setup.py compiles every robust_ctrl/controllers/*.hpp, in one translation
// unit of their own: a new law is its header and one REGISTER_LAW line, no
// other C++ edit.
//
// Interface (stable; additions only):
//   class MyLaw : public Law {
//    public:
//     explicit MyLaw(const LawSpec &spec);   // read typed gains ONCE here:
//                                            // spec.gain("kp") -> Rows (B, nv);
//                                            // a gain or flag it does not read
//                                            // is refused, named (refuse_unread)
//     void torque(Eigen::Index r, const Point &x, const double *state,
//                 double *out) override;     // out: (nv,) torques of run r
//     void advance(Eigen::Index r, const Point &x, double *state,
//                  double dt) override;      // optional: state (nv,) in place
//     bool stateful() const override;        // optional: it has a state (nv,)
//     bool needs_nominal() const override;   // optional: it reads spec.nominal
//     long long nominal_calls() const override;  // with a NominalDynamics: its calls()
//   };
//   REGISTER_LAW("my_law", MyLaw)            // the Python NativeLaw's kind
//
// r is the run's row in the law's group (its gains' row: gains are (B, nv),
// B the group's runs); a Point is what the run's law sees at one instant.
// Its e is q_d (-) q on the joints' manifold (pinocchio::difference, as the
// Python laws' TrackingState.e), so a law that reads e and de, never q_d - q,
// takes continuous joints (nq = 2 per joint, nv = 1) as it takes the others.
// torque is called once per run per control instant, then (unless it is
// the run's last instant) advance with the control period dt. A stateful
// law's state row (nv,) is the Python batch's own array, written in place;
// the loop logs it before advance. A law that needs the nominal model gets
// it as spec.nominal (a Body, non-null) and keeps its own BodyData.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include "body.hpp"
#include "common.hpp"

namespace robust_ctrl_native {

// What one run's law sees at one control instant (pointers into the loop's
// buffers, valid during the call).
struct Point {
  double t;                             // time, s
  const double *q, *dq;                 // measured state, (nq,) and (nv,)
  const double *q_d, *dq_d, *ddq_d;     // reference, (nq,), (nv,), (nv,)
  const double *e, *de;                 // errors q_d (-) q and dq_d - dq, (nv,)
  Eigen::Index nq, nv;
};

// Everything a law is built from: the Python NativeLaw's fields.
struct LawSpec {
  std::string kind;                     // the registry key
  Eigen::Index runs = 0, nv = 0;        // every gain is (runs, nv)
  std::map<std::string, Rows> gains;
  Switching switching{""};
  std::map<std::string, bool> flags;    // law-specific readings, e.g. "additive"
  std::shared_ptr<Body> nominal;        // null unless given

  // Gain `name`, (runs, nv); throws naming the law and the gain if absent.
  const Rows &gain(const std::string &name) const {
    read_.insert(name);
    const auto found = gains.find(name);
    if (found == gains.end()) throw std::invalid_argument(kind + " needs the gain " + name);
    return found->second;
  }
  // Gain `name`, or null where it is optional and absent.
  const Rows *optional_gain(const std::string &name) const {
    read_.insert(name);
    const auto found = gains.find(name);
    return found == gains.end() ? nullptr : &found->second;
  }
  // Flag `name`, false when absent.
  bool flag(const std::string &name) const {
    read_flags_.insert(name);
    const auto found = flags.find(name);
    return found != flags.end() && found->second;
  }
  // Throws naming the first gain or flag given that the law did not read:
  // a gain the twin ignores would be silently lost (called once the law is built).
  void refuse_unread() const {
    for (const auto &item : gains)
      if (!read_.count(item.first))
        throw std::invalid_argument(kind + " does not read the gain '" + item.first +
                                    "' (it reads " + joined(read_) + ")");
    for (const auto &item : flags)
      if (!read_flags_.count(item.first))
        throw std::invalid_argument(kind + " does not read the flag '" + item.first +
                                    "' (it reads " + joined(read_flags_) + ")");
  }
  // The nominal model; throws unless given.
  const Body &nominal_body() const {
    if (!nominal) throw std::invalid_argument(kind + " needs its nominal Body");
    return *nominal;
  }

 private:
  static std::string joined(const std::set<std::string> &names) {
    std::string out;
    for (const auto &name : names) out += (out.empty() ? "" : ", ") + name;
    return out.empty() ? "none" : out;
  }
  mutable std::set<std::string> read_, read_flags_;  // what the law asked for
};

class Law {
 public:
  virtual ~Law() = default;
  // Run r's torques (nv,) into `out`; `state` is its state row, or null.
  virtual void torque(Eigen::Index r, const Point &x, const double *state, double *out) = 0;
  // Run r's state moved forward by one control period dt (s), in place.
  virtual void advance(Eigen::Index r, const Point &x, double *state, double dt) {
    static_cast<void>(r), static_cast<void>(x), static_cast<void>(state),
        static_cast<void>(dt);
  }
  // Whether the law has a state (nv,) per run.
  virtual bool stateful() const { return false; }
  // Whether the law reads the nominal model.
  virtual bool needs_nominal() const { return false; }
  // The Pinocchio calls (RNEA) this twin has made on the nominal model: the
  // law's own share of a period's floor (benchmarks/speed.py).
  virtual long long nominal_calls() const { return 0; }
};

// RNEA on the nominal model at one run's measured state, for model-based
// laws (u_eq of SMC, computed torque): its own BodyData per law.
class NominalDynamics {
 public:
  explicit NominalDynamics(const LawSpec &spec)
      : body_(spec.nominal), data_(spec.nominal_body()) {}

  // tau = RNEA(q, dq, ddq) of the nominal model, (nv,); valid until the next call.
  const Vector &inverse(const Point &x, const Vector &ddq) {
    q_ = Eigen::Map<const Vector>(x.q, x.nq);
    v_ = Eigen::Map<const Vector>(x.dq, x.nv);
    ++calls_;
    return body_->inverse(data_, q_, v_, ddq);
  }

  // RNEA calls made (inverse).
  long long calls() const { return calls_; }

 private:
  std::shared_ptr<Body> body_;
  BodyData data_;
  Vector q_, v_;
  long long calls_ = 0;
};

using LawFactory = std::function<std::unique_ptr<Law>(const LawSpec &)>;

// Every registered law, by key, with how many run-instants its twin has
// computed in this process (law_rows(): a test's proof that it ran).
struct LawEntry {
  LawFactory make;
  long long rows = 0;  // touched with the GIL held (ControlLoop::run)
  long long nominal_calls = 0;  // its twins' RNEA calls (Law::nominal_calls), likewise
};

inline std::map<std::string, LawEntry> &law_registry() {
  static std::map<std::string, LawEntry> registry;
  return registry;
}

inline bool register_law(const std::string &key, LawFactory make) {
  auto &registry = law_registry();
  if (registry.count(key)) throw std::logic_error("law " + key + " registered twice");
  registry[key] = LawEntry{std::move(make)};
  return true;
}

inline LawEntry &law_entry(const std::string &key) {
  const auto found = law_registry().find(key);
  if (found == law_registry().end()) {
    std::string known;
    for (const auto &item : law_registry()) known += (known.empty() ? "" : ", ") + item.first;
    throw std::invalid_argument("unknown native law " + key + " (known: " + known + ")");
  }
  return found->second;
}

}  // namespace robust_ctrl_native

// Registers law class `Class` under `key` at load time (in a law's header).
#define REGISTER_LAW(key, Class)                                             \
  namespace robust_ctrl_native {                                             \
  inline const bool registered_##Class = register_law(                       \
      key, [](const LawSpec &spec) -> std::unique_ptr<Law> {                 \
        auto law = std::make_unique<Class>(spec);                            \
        spec.refuse_unread();                                                \
        return law;                                                          \
      });                                                                    \
  }
