// The plant's RK4 stages in C++: one control period of the arm beneath a prescribed drone base,
// with Pinocchio's own RNEA and CRBA (header-only: no link to the Python bindings' library).
//
// The Python side (ama_pin/sim/plant_ext.py) hands over the floating-base model as arrays (joint
// kinds, parents, placements, inertias, armature, gravity); this file rebuilds the same
// pinocchio::Model and integrates, per RK4 stage (the arm block a after the base block b),
//
//     q̈ = M_aa⁻¹ (τ + d(t) − τ_f(q̇) − RNEA_a(q, v, [a_b; 0])),
//
// the arithmetic of ama_pin.sim.plant.ReferencePlant, stage for stage.

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Cholesky>

#include "pinocchio/multibody.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/algorithm/crba.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

namespace nb = nanobind;
using Vec = Eigen::VectorXd;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <nb::ssize_t... Shape>
using In = nb::ndarray<const double, nb::numpy, nb::c_contig, nb::device::cpu, nb::shape<Shape...>>;
using InOut = nb::ndarray<double, nb::numpy, nb::c_contig, nb::device::cpu, nb::ndim<1>>;

namespace {

// The joints a plant may have (Pinocchio's default collection less the ones no arm under a drone
// uses): a smaller variant than the default's 25 joint types, so faster to visit and to compile.
template <typename _Scalar, int _Options>
struct PlantJointsTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;
  typedef pinocchio::JointModelFreeFlyerTpl<Scalar, Options> JointModelFreeFlyer;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelMimicTpl<Scalar, Options, PlantJointsTpl> JointModelMimic;
  typedef boost::variant<JointModelFreeFlyer, JointModelRX, JointModelRY, JointModelRZ,
                         JointModelPX, JointModelPY, JointModelPZ, JointModelRevoluteUnaligned,
                         boost::recursive_wrapper<JointModelMimic>>
      JointModelVariant;
  typedef boost::variant<
      pinocchio::JointDataFreeFlyerTpl<Scalar, Options>,
      pinocchio::JointDataRevoluteTpl<Scalar, Options, 0>,
      pinocchio::JointDataRevoluteTpl<Scalar, Options, 1>,
      pinocchio::JointDataRevoluteTpl<Scalar, Options, 2>,
      pinocchio::JointDataPrismaticTpl<Scalar, Options, 0>,
      pinocchio::JointDataPrismaticTpl<Scalar, Options, 1>,
      pinocchio::JointDataPrismaticTpl<Scalar, Options, 2>,
      pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options>,
      boost::recursive_wrapper<pinocchio::JointDataMimicTpl<Scalar, Options, PlantJointsTpl>>>
      JointDataVariant;
};
using Joints = PlantJointsTpl<double, 0>;
using Model = pinocchio::ModelTpl<double, 0, PlantJointsTpl>;
using Data = pinocchio::DataTpl<double, 0, PlantJointsTpl>;
using JointModel = pinocchio::JointModelTpl<double, 0, PlantJointsTpl>;

// Joint kinds, numbered as ama_pin.sim.plant_ext.JOINT_KINDS.
enum Kind { FREE_FLYER = 0, RX, RY, RZ, PX, PY, PZ, REVOLUTE_UNALIGNED };

JointModel make_joint(int kind, const double *axis) {
  switch (kind) {
    case FREE_FLYER: return Joints::JointModelFreeFlyer();
    case RX: return Joints::JointModelRX();
    case RY: return Joints::JointModelRY();
    case RZ: return Joints::JointModelRZ();
    case PX: return Joints::JointModelPX();
    case PY: return Joints::JointModelPY();
    case PZ: return Joints::JointModelPZ();
    case REVOLUTE_UNALIGNED:
      return Joints::JointModelRevoluteUnaligned(axis[0], axis[1], axis[2]);
  }
  throw std::invalid_argument("joint kind " + std::to_string(kind) + " is not supported");
}

class ArmStages {
 public:
  // kinds, parents (J,); axes (J, 3); placements (J, 4, 4); masses (J,); levers (J, 3);
  // rotational inertias (J, 3, 3) about the centre of mass; armature (nv,); gravity (3,);
  // n_arm: the last n_arm velocity coordinates are the arm's.
  ArmStages(In<-1> kinds, In<-1> parents, In<-1, 3> axes, In<-1, 4, 4> placements,
            In<-1> masses, In<-1, 3> levers, In<-1, 3, 3> inertias, In<-1> armature,
            In<3> gravity, int n_arm) {
    const size_t nj = kinds.shape(0);
    if (parents.shape(0) != nj || axes.shape(0) != nj || placements.shape(0) != nj ||
        masses.shape(0) != nj || levers.shape(0) != nj || inertias.shape(0) != nj)
      throw std::invalid_argument("joint arrays differ in length");
    for (size_t j = 0; j < nj; ++j) {
      const double *t = placements.data() + 16 * j;
      Eigen::Matrix3d rot;
      Eigen::Vector3d pos;
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) rot(r, c) = t[4 * r + c];
        pos(r) = t[4 * r + 3];
      }
      const auto id = model_.addJoint(static_cast<pinocchio::JointIndex>(parents(j)),
                                      make_joint(static_cast<int>(kinds(j)), axes.data() + 3 * j),
                                      pinocchio::SE3(rot, pos), "joint" + std::to_string(j + 1));
      Eigen::Matrix3d inertia;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) inertia(r, c) = inertias(j, r, c);
      model_.inertias[id] = pinocchio::Inertia(masses(j), Eigen::Vector3d(levers(j, 0), levers(j, 1),
                                                                          levers(j, 2)), inertia);
    }
    if (armature.shape(0) != static_cast<size_t>(model_.nv))
      throw std::invalid_argument("armature has " + std::to_string(armature.shape(0)) +
                                  " entries, the model " + std::to_string(model_.nv) + " velocities");
    for (int i = 0; i < model_.nv; ++i) model_.armature[i] = armature(i);
    model_.gravity.linear(Eigen::Vector3d(gravity(0), gravity(1), gravity(2)));
    if (n_arm < 1 || n_arm > model_.nv || n_arm > model_.nq)
      throw std::invalid_argument("n_arm must be in 1 … nv");
    n_ = n_arm;
    nb_ = model_.nv - n_arm;
    nqb_ = model_.nq - n_arm;
    data_ = Data(model_);
    qf_ = Vec::Zero(model_.nq);
    vf_ = Vec::Zero(model_.nv);
    af_ = Vec::Zero(model_.nv);
    rhs_ = Vec::Zero(n_);
    m_aa_ = Eigen::MatrixXd::Zero(n_, n_);
    llt_ = Eigen::LLT<Eigen::MatrixXd>(n_);
  }

  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }

  // RNEA(q, v, a) (nv,) and CRBA(q) (nv, nv), symmetric: the rebuilt model checked against the
  // Python one.
  nb::tuple dynamics(In<-1> q, In<-1> v, In<-1> a) {
    check_len(q.shape(0), model_.nq, "q");
    check_len(v.shape(0), model_.nv, "v");
    check_len(a.shape(0), model_.nv, "a");
    const Eigen::Map<const Vec> qm(q.data(), model_.nq), vm(v.data(), model_.nv),
        am(a.data(), model_.nv);
    Vec tau = pinocchio::rnea(model_, data_, qm, vm, am);
    RowMat m = pinocchio::crba(model_, data_, qm);
    m.triangularView<Eigen::StrictlyLower>() = m.transpose().triangularView<Eigen::StrictlyLower>();
    return nb::make_tuple(to_numpy(tau.data(), {static_cast<size_t>(model_.nv)}),
                          to_numpy(m.data(), {static_cast<size_t>(model_.nv),
                                              static_cast<size_t>(model_.nv)}));
  }

  // n_steps classical RK4 steps of h [s] from (q, dq) (updated in place); stage j = 0 … 2 n_steps
  // at t0 + j h / 2 has base pose base_q[j], twist base_v[j], acceleration base_a[j] and wind
  // torque wind[j]; the joint torque tau is held; friction b q̇ + c tanh(q̇ / ε).
  void advance(InOut q, InOut dq, In<-1> tau, In<-1, -1> base_q, In<-1, -1> base_v,
               In<-1, -1> base_a, In<-1, -1> wind, double h, int n_steps, double b_visc,
               double c_coul, double eps) {
    check_len(q.shape(0), n_, "q");
    check_len(dq.shape(0), n_, "dq");
    check_len(tau.shape(0), n_, "tau");
    const size_t m = 2 * static_cast<size_t>(n_steps) + 1;
    if (n_steps < 1) throw std::invalid_argument("n_steps must be >= 1");
    check_rows(base_q, m, nqb_, "base_q");
    check_rows(base_v, m, nb_, "base_v");
    check_rows(base_a, m, nb_, "base_a");
    check_rows(wind, m, n_, "wind");
    b_ = b_visc;
    c_ = c_coul;
    eps_ = eps;
    bq_ = base_q.data();
    bv_ = base_v.data();
    ba_ = base_a.data();
    wind_ = wind.data();
    tau_ = tau.data();
    Eigen::Map<Vec> qm(q.data(), n_), vm(dq.data(), n_);
    Vec q0 = qm, v0 = vm;
    Vec k1v(n_), k2v(n_), k3v(n_), k4v(n_), k2q(n_), k3q(n_), k4q(n_);
    const double hh = 0.5 * h, h6 = h / 6.0;
    for (int i = 0; i < n_steps; ++i) {
      const int j0 = 2 * i, j1 = 2 * i + 1, j2 = 2 * i + 2;
      acc(j0, q0, v0, k1v);
      k2q = v0 + hh * k1v;
      acc(j1, q0 + hh * v0, k2q, k2v);
      k3q = v0 + hh * k2v;
      acc(j1, q0 + hh * k2q, k3q, k3v);
      k4q = v0 + h * k3v;
      acc(j2, q0 + h * k3q, k4q, k4v);
      q0 = q0 + h6 * (v0 + 2.0 * k2q + 2.0 * k3q + k4q);
      v0 = v0 + h6 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    qm = q0;
    vm = v0;
  }

 private:
  template <typename QArm, typename VArm>
  void acc(int j, const QArm &q, const VArm &v, Vec &out) {
    qf_.head(nqb_) = Eigen::Map<const Vec>(bq_ + j * nqb_, nqb_);
    qf_.tail(n_) = q;
    vf_.head(nb_) = Eigen::Map<const Vec>(bv_ + j * nb_, nb_);
    vf_.tail(n_) = v;
    af_.head(nb_) = Eigen::Map<const Vec>(ba_ + j * nb_, nb_);
    const Vec &r = pinocchio::rnea(model_, data_, qf_, vf_, af_);
    for (int k = 0; k < n_; ++k) {
      const double vk = vf_[nb_ + k];
      rhs_[k] = (tau_[k] + wind_[j * n_ + k]) - r[nb_ + k] -
                (b_ * vk + c_ * std::tanh(vk / eps_));
    }
    const auto &mm = pinocchio::crba(model_, data_, qf_);
    m_aa_ = mm.bottomRightCorner(n_, n_).selfadjointView<Eigen::Upper>();
    llt_.compute(m_aa_);
    out = llt_.solve(rhs_);
  }

  static void check_len(size_t got, long want, const char *name) {
    if (got != static_cast<size_t>(want))
      throw std::invalid_argument(std::string(name) + " has " + std::to_string(got) +
                                  " entries, expected " + std::to_string(want));
  }
  static void check_rows(const In<-1, -1> &a, size_t rows, long cols, const char *name) {
    if (a.shape(0) < rows || a.shape(1) != static_cast<size_t>(cols))
      throw std::invalid_argument(std::string(name) + " must be at least (" + std::to_string(rows) +
                                  ", " + std::to_string(cols) + "), got (" +
                                  std::to_string(a.shape(0)) + ", " + std::to_string(a.shape(1)) + ")");
  }
  static nb::object to_numpy(const double *src, std::initializer_list<size_t> shape) {
    size_t count = 1;
    for (size_t s : shape) count *= s;
    double *buf = new double[count];
    std::copy(src, src + count, buf);
    nb::capsule owner(buf, [](void *p) noexcept { delete[] static_cast<double *>(p); });
    return nb::cast(nb::ndarray<nb::numpy, double>(buf, shape, owner));
  }

  Model model_;
  Data data_;
  int n_ = 0, nb_ = 0, nqb_ = 0;
  Vec qf_, vf_, af_, rhs_;
  Eigen::MatrixXd m_aa_;
  Eigen::LLT<Eigen::MatrixXd> llt_;
  double b_ = 0, c_ = 0, eps_ = 1;
  const double *bq_ = nullptr, *bv_ = nullptr, *ba_ = nullptr, *wind_ = nullptr, *tau_ = nullptr;
};

}  // namespace

NB_MODULE(_plant_rk4, m) {
  m.doc() = "The plant's RK4 stages in C++ with Pinocchio's RNEA and CRBA (ama_pin.sim.compiled_plant).";
  // Stages still held by a plant when the interpreter exits are freed with the process;
  // nanobind would report each as a leak on stderr at shutdown.
  nb::set_leak_warnings(false);
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  nb::class_<ArmStages>(m, "ArmStages")
      .def(nb::init<In<-1>, In<-1>, In<-1, 3>, In<-1, 4, 4>, In<-1>, In<-1, 3>, In<-1, 3, 3>,
                    In<-1>, In<3>, int>(),
           nb::arg("kinds"), nb::arg("parents"), nb::arg("axes"), nb::arg("placements"),
           nb::arg("masses"), nb::arg("levers"), nb::arg("inertias"), nb::arg("armature"),
           nb::arg("gravity"), nb::arg("n_arm"))
      .def_prop_ro("nq", &ArmStages::nq)
      .def_prop_ro("nv", &ArmStages::nv)
      .def("dynamics", &ArmStages::dynamics, nb::arg("q"), nb::arg("v"), nb::arg("a"))
      // q and dq are written in place: never a converted copy (a wrong array is a TypeError)
      .def("advance", &ArmStages::advance, nb::arg("q").noconvert(), nb::arg("dq").noconvert(),
           nb::arg("tau"),
           nb::arg("base_q"), nb::arg("base_v"), nb::arg("base_a"), nb::arg("wind"), nb::arg("h"),
           nb::arg("n_steps"), nb::arg("b_visc"), nb::arg("c_coul"), nb::arg("eps"));
}
