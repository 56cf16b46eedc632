// absmc._native: Pinocchio's passes and a control step kernel in one compiled call, and the
// simulator's RK4 step around Pinocchio's ABA (docs/design.md §8).
//
// From Python, one control step costs three calls into Pinocchio's bindings (CRBA, Coriolis
// matrix, gravity) and one into the numba kernel of the law; each crossing costs about as
// much as the small linear algebra behind it. Here a Step object runs the same three
// Pinocchio algorithms, instantiated from Pinocchio's headers, on its own model and data,
// then calls the law's kernel (a numba cfunc, absmc/compiled/kernels.py) through its C
// address: one Python call per control period.
//
// The model is rebuilt here from the numbers of the Python one (joint kinds, parents,
// placements, inertias, armature, gravity; absmc/compiled/bridge.py flattens it), so nothing of
// Pinocchio's binary interface crosses between this module and the `pin` package: the
// headers it was compiled with need not be those of the installed `pin`. The tests compare
// M, C and G with the Python bindings' on every arm absmc loads.

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#if __has_include(<pinocchio/multibody.hpp>)
#include <pinocchio/multibody.hpp>  // Pinocchio 4
#else
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <cmath>
#include <cstdint>
#include <exception>
#include <string>
#include <utility>
#include <vector>

namespace pin = pinocchio;

namespace absmc_native {

// The joints absmc's arms have (the kinds of JointKind), and no others: Pinocchio's
// algorithms are instantiated for each alternative of the joint variant, so a collection of
// 12 instead of Pinocchio's default 25 (free flyer, spherical, composite, mimic, ...) keeps
// the compile short.
template<typename _Scalar, int _Options>
struct ArmJointCollectionTpl {
  typedef _Scalar Scalar;
  static constexpr int Options = _Options;

  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 0> JointModelRX;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 1> JointModelRY;
  typedef pinocchio::JointModelRevoluteTpl<Scalar, Options, 2> JointModelRZ;
  typedef pinocchio::JointModelRevoluteUnalignedTpl<Scalar, Options> JointModelRevoluteUnaligned;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 0> JointModelRUBX;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 1> JointModelRUBY;
  typedef pinocchio::JointModelRevoluteUnboundedTpl<Scalar, Options, 2> JointModelRUBZ;
  typedef pinocchio::JointModelRevoluteUnboundedUnalignedTpl<Scalar, Options>
      JointModelRevoluteUnboundedUnaligned;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 0> JointModelPX;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 1> JointModelPY;
  typedef pinocchio::JointModelPrismaticTpl<Scalar, Options, 2> JointModelPZ;
  typedef pinocchio::JointModelPrismaticUnalignedTpl<Scalar, Options> JointModelPrismaticUnaligned;

  typedef boost::variant<JointModelRX, JointModelRY, JointModelRZ, JointModelRevoluteUnaligned,
                         JointModelRUBX, JointModelRUBY, JointModelRUBZ,
                         JointModelRevoluteUnboundedUnaligned, JointModelPX, JointModelPY,
                         JointModelPZ, JointModelPrismaticUnaligned>
      JointModelVariant;

  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 0> JointDataRX;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 1> JointDataRY;
  typedef pinocchio::JointDataRevoluteTpl<Scalar, Options, 2> JointDataRZ;
  typedef pinocchio::JointDataRevoluteUnalignedTpl<Scalar, Options> JointDataRevoluteUnaligned;
  typedef pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 0> JointDataRUBX;
  typedef pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 1> JointDataRUBY;
  typedef pinocchio::JointDataRevoluteUnboundedTpl<Scalar, Options, 2> JointDataRUBZ;
  typedef pinocchio::JointDataRevoluteUnboundedUnalignedTpl<Scalar, Options>
      JointDataRevoluteUnboundedUnaligned;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 0> JointDataPX;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 1> JointDataPY;
  typedef pinocchio::JointDataPrismaticTpl<Scalar, Options, 2> JointDataPZ;
  typedef pinocchio::JointDataPrismaticUnalignedTpl<Scalar, Options> JointDataPrismaticUnaligned;

  typedef boost::variant<JointDataRX, JointDataRY, JointDataRZ, JointDataRevoluteUnaligned,
                         JointDataRUBX, JointDataRUBY, JointDataRUBZ,
                         JointDataRevoluteUnboundedUnaligned, JointDataPX, JointDataPY,
                         JointDataPZ, JointDataPrismaticUnaligned>
      JointDataVariant;
};

}  // namespace absmc_native


namespace {

using Model = pin::ModelTpl<double, 0, absmc_native::ArmJointCollectionTpl>;
using Data = pin::DataTpl<double, 0, absmc_native::ArmJointCollectionTpl>;

// The law's kernel: (q, q̇, q_d, q̇_d, q̈_d, M, C, G, state, nq, nv) -> status. M and C are
// Pinocchio's column-major matrices; ``state`` points to the kernel's own buffers, in the
// order its Python owner gave them (absmc/compiled/layout.py says what they hold; this module
// does not need to know).
using LawKernel = std::int64_t (*)(const double*, const double*, const double*, const double*,
                                   const double*, const double*, const double*, const double*,
                                   double* const*, std::int64_t, std::int64_t);

// Joint kinds, in the order of absmc/compiled/bridge.py's JOINT_KINDS.
enum JointKind {
  RX, RY, RZ, REVOLUTE_UNALIGNED, RUBX, RUBY, RUBZ, REVOLUTE_UNBOUNDED_UNALIGNED,
  PX, PY, PZ, PRISMATIC_UNALIGNED, N_KINDS
};

// A Python buffer of float64 (or int64) values, C-contiguous, released on scope exit.
class Buffer {
 public:
  Buffer() = default;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  ~Buffer() { release(); }

  // Take ``obj``'s buffer if it holds exactly ``n`` C-contiguous items of type ``code``
  // ('d' or 'q'); false otherwise, with no Python error left set.
  bool take(PyObject* obj, Py_ssize_t n, char code = 'd') {
    release();
    if (PyObject_GetBuffer(obj, &view_, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
      PyErr_Clear();
      return false;
    }
    held_ = true;
    return check(n, code);
  }

  // As take, for a one-dimensional vector of ``n`` float64 (an (n, 1) array is refused).
  bool take_vector(PyObject* obj, Py_ssize_t n) { return take(obj, n) && view_.ndim == 1; }

 private:
  bool check(Py_ssize_t n, char code) {
    const char* f = view_.format;
    if (f != nullptr && (f[0] == '<' || f[0] == '=' || f[0] == '@')) ++f;
    bool is_long = code == 'q' && f != nullptr && (f[0] == 'l' || f[0] == 'q') && f[1] == 0;
    bool ok = view_.itemsize == 8 && view_.len == n * 8 && f != nullptr &&
              ((code == 'd' && f[0] == 'd' && f[1] == 0) || is_long);
    if (!ok) release();
    return ok;
  }

 public:
  double* doubles() const { return static_cast<double*>(view_.buf); }
  const std::int64_t* longs() const { return static_cast<const std::int64_t*>(view_.buf); }

 private:
  void release() {
    if (held_) PyBuffer_Release(&view_);
    held_ = false;
  }
  Py_buffer view_{};
  bool held_ = false;
};

bool take_or_raise(Buffer& b, PyObject* obj, Py_ssize_t n, const char* what, char code = 'd') {
  if (b.take(obj, n, code)) return true;
  PyErr_Format(PyExc_ValueError, "absmc._native: %s must be a C-contiguous %s array of %zd values",
               what, code == 'd' ? "float64" : "int64", n);
  return false;
}

// ------------------------------------------------------------------------------ Model
struct ModelObject {
  PyObject_HEAD
  Model* model;
  Data* data;  // for Model.dynamics (the tests' comparison)
};

void add_joint(Model& model, long kind, pin::JointIndex parent, const double* axis,
               const double* placement, const double* inertia, const std::string& name) {
  Eigen::Matrix3d R;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) R(r, c) = placement[3 * r + c];
  const pin::SE3 joint_placement(R, Eigen::Vector3d(placement[9], placement[10], placement[11]));
  const Eigen::Vector3d a(axis[0], axis[1], axis[2]);
  pin::JointIndex id = 0;
  switch (kind) {
    case RX: id = model.addJoint(parent, pin::JointModelRX(), joint_placement, name); break;
    case RY: id = model.addJoint(parent, pin::JointModelRY(), joint_placement, name); break;
    case RZ: id = model.addJoint(parent, pin::JointModelRZ(), joint_placement, name); break;
    case REVOLUTE_UNALIGNED:
      id = model.addJoint(parent, pin::JointModelRevoluteUnaligned(a), joint_placement, name);
      break;
    case RUBX: id = model.addJoint(parent, pin::JointModelRUBX(), joint_placement, name); break;
    case RUBY: id = model.addJoint(parent, pin::JointModelRUBY(), joint_placement, name); break;
    case RUBZ: id = model.addJoint(parent, pin::JointModelRUBZ(), joint_placement, name); break;
    case REVOLUTE_UNBOUNDED_UNALIGNED:
      id = model.addJoint(parent, pin::JointModelRevoluteUnboundedUnaligned(a), joint_placement,
                          name);
      break;
    case PX: id = model.addJoint(parent, pin::JointModelPX(), joint_placement, name); break;
    case PY: id = model.addJoint(parent, pin::JointModelPY(), joint_placement, name); break;
    case PZ: id = model.addJoint(parent, pin::JointModelPZ(), joint_placement, name); break;
    case PRISMATIC_UNALIGNED:
      id = model.addJoint(parent, pin::JointModelPrismaticUnaligned(a), joint_placement, name);
      break;
  }
  // inertia: mass, centre of mass (3), rotational inertia about it (xx, xy, yy, xz, yz, zz)
  const Eigen::Vector3d com(inertia[1], inertia[2], inertia[3]);
  const pin::Symmetric3 I(inertia[4], inertia[5], inertia[6], inertia[7], inertia[8], inertia[9]);
  model.appendBodyToJoint(id, pin::Inertia(inertia[0], com, I), pin::SE3::Identity());
}

// Model(kinds, parents, axes, placements, inertias, armature, gravity)
int model_init(ModelObject* self, PyObject* args, PyObject* kwargs) {
  static const char* names[] = {"kinds", "parents", "axes", "placements", "inertias",
                                "armature", "gravity", nullptr};
  PyObject *kinds_o, *parents_o, *axes_o, *placements_o, *inertias_o, *armature_o, *gravity_o;
  if (!PyArg_ParseTupleAndKeywords(args, kwargs, "OOOOOOO", const_cast<char**>(names),
                                   &kinds_o, &parents_o, &axes_o, &placements_o, &inertias_o,
                                   &armature_o, &gravity_o))
    return -1;
  if (self->model != nullptr) {  // a Step may hold this model: it is never replaced
    PyErr_SetString(PyExc_TypeError, "absmc._native.Model is initialised once");
    return -1;
  }
  Py_ssize_t nj = PyObject_Length(kinds_o);
  if (nj < 0) return -1;
  Buffer kinds, parents, axes, placements, inertias, gravity, armature;
  if (!take_or_raise(kinds, kinds_o, nj, "kinds", 'q') ||
      !take_or_raise(parents, parents_o, nj, "parents", 'q') ||
      !take_or_raise(axes, axes_o, 3 * nj, "axes") ||
      !take_or_raise(placements, placements_o, 12 * nj, "placements") ||
      !take_or_raise(inertias, inertias_o, 10 * nj, "inertias") ||
      !take_or_raise(gravity, gravity_o, 3, "gravity"))
    return -1;
  auto* model = new Model();
  try {
    for (Py_ssize_t i = 0; i < nj; ++i) {
      const long kind = kinds.longs()[i];
      const std::int64_t parent = parents.longs()[i];
      if (kind < 0 || kind >= N_KINDS || parent < 0 || parent > i) {
        delete model;
        PyErr_Format(PyExc_ValueError, "absmc._native: joint %zd has kind %ld, parent %lld",
                     i + 1, kind, static_cast<long long>(parent));
        return -1;
      }
      add_joint(*model, kind, static_cast<pin::JointIndex>(parent), axes.doubles() + 3 * i,
                placements.doubles() + 12 * i, inertias.doubles() + 10 * i,
                "joint" + std::to_string(i + 1));
    }
  } catch (const std::exception& e) {
    delete model;
    PyErr_Format(PyExc_ValueError, "absmc._native: %s", e.what());
    return -1;
  }
  if (!take_or_raise(armature, armature_o, model->nv, "armature")) {
    delete model;
    return -1;
  }
  for (int k = 0; k < model->nv; ++k) model->armature[k] = armature.doubles()[k];
  for (int k = 0; k < 3; ++k) model->gravity.linear()[k] = gravity.doubles()[k];
  self->model = model;
  self->data = new Data(*model);
  return 0;
}

void model_dealloc(ModelObject* self) {
  delete self->data;
  delete self->model;
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

bool ready(const ModelObject* self) {
  if (self->model != nullptr) return true;
  PyErr_SetString(PyExc_ValueError, "absmc._native.Model was not initialised");
  return false;
}

// Model.dynamics(q, v, M, C, G): Pinocchio's M (upper triangle, as CRBA leaves it), C and G.
PyObject* model_dynamics(ModelObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (!ready(self)) return nullptr;
  if (nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "dynamics(q, v, M, C, G) takes 5 arrays");
    return nullptr;
  }
  const Model& m = *self->model;
  Data& d = *self->data;
  const Py_ssize_t nq = m.nq, nv = m.nv;
  Buffer q, v, M, C, G;
  if (!take_or_raise(q, args[0], nq, "q") || !take_or_raise(v, args[1], nv, "v") ||
      !take_or_raise(M, args[2], nv * nv, "M") || !take_or_raise(C, args[3], nv * nv, "C") ||
      !take_or_raise(G, args[4], nv, "G"))
    return nullptr;
  const Eigen::Map<const Eigen::VectorXd> qm(q.doubles(), nq), vm(v.doubles(), nv);
  pin::crba(m, d, qm);
  pin::computeCoriolisMatrix(m, d, qm, vm);
  pin::computeGeneralizedGravity(m, d, qm);
  using RowMajor = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::Map<RowMajor>(M.doubles(), nv, nv) = d.M.triangularView<Eigen::Upper>();
  Eigen::Map<RowMajor>(C.doubles(), nv, nv) = d.C;
  Eigen::Map<Eigen::VectorXd>(G.doubles(), nv) = d.g;
  Py_RETURN_NONE;
}

PyObject* model_nq(ModelObject* self, void*) {
  return ready(self) ? PyLong_FromLong(self->model->nq) : nullptr;
}

PyObject* model_nv(ModelObject* self, void*) {
  return ready(self) ? PyLong_FromLong(self->model->nv) : nullptr;
}

PyMethodDef model_methods[] = {
    {"dynamics", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(model_dynamics)),
     METH_FASTCALL,
     "dynamics(q, v, M, C, G): fill M (upper triangle), C (C-ordered) and G at (q, v)."},
    {nullptr, nullptr, 0, nullptr}};

PyGetSetDef model_getset[] = {
    {"nq", reinterpret_cast<getter>(model_nq), nullptr, "Configuration size.", nullptr},
    {"nv", reinterpret_cast<getter>(model_nv), nullptr, "Velocity size.", nullptr},
    {nullptr, nullptr, nullptr, nullptr, nullptr}};

PyTypeObject ModelType = {PyVarObject_HEAD_INIT(nullptr, 0)};

// ------------------------------------------------------------------------------ Step
struct StepObject {
  PyObject_HEAD
  ModelObject* owner;       // keeps the model alive
  Data* data;          // this step's own workspace
  LawKernel law;
  bool vector_space;        // z1 = q − q_d; else z1 = q ⊖ q_d (pin::difference) here
  Py_buffer z1;             // where q ⊖ q_d goes (nv values)
  bool has_z1;
  std::vector<Py_buffer>* views;  // the kernel's state buffers, held for its lifetime
  std::vector<double*>* state;    // their addresses, as the kernel takes them
};

void step_dealloc(StepObject* self) {
  if (self->views != nullptr) {
    for (Py_buffer& view : *self->views) PyBuffer_Release(&view);
  }
  if (self->has_z1) PyBuffer_Release(&self->z1);
  delete self->views;
  delete self->state;
  delete self->data;
  Py_XDECREF(self->owner);
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

// Take a writable, C-contiguous float64 buffer of ``obj`` into ``view``; false with a Python
// error set otherwise (``view`` then holds nothing).
bool take_writable(PyObject* obj, Py_buffer* view, const char* what) {
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0)
    return false;
  if (view->itemsize != 8 || view->format == nullptr || std::string(view->format).back() != 'd') {
    PyBuffer_Release(view);
    PyErr_Format(PyExc_ValueError, "absmc._native.Step: %s must hold float64 values", what);
    return false;
  }
  return true;
}

// Step(model, law_address, vector_space, z1, state): ``z1`` a writable float64 buffer of nv
// values (the kernel's z1, written here when q is not in a vector space); ``state`` a tuple of
// writable float64 buffers handed to the kernel, in order. Their sizes are the Python owner's
// to check (absmc.compiled.layout.ControllerState.check_sizes).
int step_init(StepObject* self, PyObject* args, PyObject*) {
  PyObject *model_o, *z1_o, *state_o;
  unsigned long long address;
  int vector_space;
  if (!PyArg_ParseTuple(args, "O!KpOO!", &ModelType, &model_o, &address, &vector_space, &z1_o,
                        &PyTuple_Type, &state_o))
    return -1;
  auto* owner = reinterpret_cast<ModelObject*>(model_o);
  if (!ready(owner)) return -1;
  if (address == 0) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Step: the law's address is 0");
    return -1;
  }
  if (self->owner != nullptr || self->views != nullptr || self->has_z1) {
    PyErr_SetString(PyExc_TypeError, "absmc._native.Step is initialised once");
    return -1;
  }
  const Py_ssize_t nv = owner->model->nv;
  if (!take_writable(z1_o, &self->z1, "z1")) return -1;
  self->has_z1 = true;
  if (self->z1.len != nv * 8) {
    PyErr_Format(PyExc_ValueError, "absmc._native.Step: z1 must hold %zd values", nv);
    return -1;  // step_dealloc releases what was taken
  }
  const Py_ssize_t n_state = PyTuple_GET_SIZE(state_o);
  self->views = new std::vector<Py_buffer>();
  self->views->reserve(n_state);
  self->state = new std::vector<double*>();
  for (Py_ssize_t k = 0; k < n_state; ++k) {
    Py_buffer view;
    if (!take_writable(PyTuple_GET_ITEM(state_o, k), &view, "every state buffer")) return -1;
    self->views->push_back(view);
    self->state->push_back(static_cast<double*>(view.buf));
  }
  Py_INCREF(model_o);
  self->owner = owner;
  self->data = new Data(*owner->model);
  self->law = reinterpret_cast<LawKernel>(static_cast<std::uintptr_t>(address));
  self->vector_space = vector_space != 0;
  return 0;
}

// Step.run(q, v, q_d, v_d, a_d) -> status: the kernel's (0 OK, 1 bad input), or −1 when an
// input is not a C-contiguous float64 vector of the model's size (nothing computed).
PyObject* step_run(StepObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (self->owner == nullptr) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Step was not initialised");
    return nullptr;
  }
  if (nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "run(q, v, q_d, v_d, a_d) takes 5 arrays");
    return nullptr;
  }
  const Model& m = *self->owner->model;
  Data& d = *self->data;
  const Py_ssize_t nq = m.nq, nv = m.nv;
  Buffer q, v, q_d, v_d, a_d;
  if (!q.take_vector(args[0], nq) || !v.take_vector(args[1], nv) ||
      !q_d.take_vector(args[2], nq) || !v_d.take_vector(args[3], nv) ||
      !a_d.take_vector(args[4], nv))
    return PyLong_FromLong(-1);
  const Eigen::Map<const Eigen::VectorXd> qm(q.doubles(), nq), vm(v.doubles(), nv);
  if (!self->vector_space) {
    const Eigen::Map<const Eigen::VectorXd> q_dm(q_d.doubles(), nq);
    Eigen::Map<Eigen::VectorXd> z1(static_cast<double*>(self->z1.buf), nv);
    pin::difference(m, q_dm, qm, z1);
  }
  pin::crba(m, d, qm);
  pin::computeCoriolisMatrix(m, d, qm, vm);
  pin::computeGeneralizedGravity(m, d, qm);
  const std::int64_t status = self->law(q.doubles(), v.doubles(), q_d.doubles(), v_d.doubles(),
                                        a_d.doubles(), d.M.data(), d.C.data(), d.g.data(),
                                        self->state->data(), nq, nv);
  return PyLong_FromLongLong(status);
}

PyMethodDef step_methods[] = {
    {"run", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(step_run)),
     METH_FASTCALL,
     "run(q, v, q_d, v_d, a_d) -> status: Pinocchio's passes, then the law's kernel."},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject StepType = {PyVarObject_HEAD_INIT(nullptr, 0)};

// ------------------------------------------------------------------------------ Plant
// The simulator's RK4 step (absmc/plants/pinocchio.py): Pinocchio's ABA at the four stages and the
// stages' arithmetic term for term in the order of the plant's manifold step, with q ⊕ dq =
// pin::integrate (on a vector space exactly q + dq, so also kernels.rk4_stage's numbers).
struct PlantObject {
  PyObject_HEAD
  ModelObject* owner;
  Data* data;
  PyObject* out_o[2];  // the step's result q_next (nq,), q̇_next (nv,)
  Py_buffer out[2];
  // scratch: the stage state (q_s, q̇_s), q̇₂, q̇₃, q̈₁…q̈₃, the stage torque, a tangent step
  Eigen::VectorXd *q_s, *v_s, *v2, *v3, *a1, *a2, *a3, *tau_d, *dq;
  double velocity_bound;
};

void plant_dealloc(PlantObject* self) {
  for (int k = 0; k < 2; ++k) {
    if (self->out_o[k] != nullptr) {
      PyBuffer_Release(&self->out[k]);
      Py_DECREF(self->out_o[k]);
    }
  }
  for (Eigen::VectorXd* x : {self->q_s, self->v_s, self->v2, self->v3, self->a1, self->a2,
                             self->a3, self->tau_d, self->dq})
    delete x;
  delete self->data;
  Py_XDECREF(self->owner);
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

// Plant(model, q_next, v_next, velocity_bound)
int plant_init(PlantObject* self, PyObject* args, PyObject*) {
  PyObject *model_o, *out_o[2];
  double bound;
  if (!PyArg_ParseTuple(args, "O!OOd", &ModelType, &model_o, &out_o[0], &out_o[1], &bound))
    return -1;
  auto* owner = reinterpret_cast<ModelObject*>(model_o);
  if (!ready(owner)) return -1;
  if (self->owner != nullptr || self->out_o[0] != nullptr) {
    PyErr_SetString(PyExc_TypeError, "absmc._native.Plant is initialised once");
    return -1;
  }
  const Py_ssize_t nq = owner->model->nq, nv = owner->model->nv;
  const Py_ssize_t sizes[2] = {nq, nv};
  for (int k = 0; k < 2; ++k) {
    if (PyObject_GetBuffer(out_o[k], &self->out[k],
                           PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0)
      return -1;  // plant_dealloc releases what was taken
    Py_INCREF(out_o[k]);
    self->out_o[k] = out_o[k];
    if (self->out[k].itemsize != 8 || self->out[k].len != sizes[k] * 8) {
      PyErr_Format(PyExc_ValueError,
                   "absmc._native.Plant: q_next and v_next must hold %zd and %zd float64", nq,
                   nv);
      return -1;
    }
  }
  Py_INCREF(model_o);
  self->owner = owner;
  self->data = new Data(*owner->model);
  self->q_s = new Eigen::VectorXd(nq);
  for (Eigen::VectorXd** x : {&self->v_s, &self->v2, &self->v3, &self->a1, &self->a2,
                              &self->a3, &self->tau_d, &self->dq})
    *x = new Eigen::VectorXd(nv);
  self->velocity_bound = bound;
  return 0;
}

// Plant.step(q, v, tau, h, d_first, d_time, k) -> ok, or None when an input is not a
// C-contiguous float64 array of its size (nothing computed). d_first (nv,): the whole
// disturbance at the first stage, or None; d_time (3, nv): its time-only part at t, t + h/2,
// t + h, or None; k (nv,): viscous friction −k ∘ q̇, or None for no disturbance at all.
// q and v may be the result buffers themselves.
PyObject* plant_step(PlantObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (self->owner == nullptr) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Plant was not initialised");
    return nullptr;
  }
  if (nargs != 7) {
    PyErr_SetString(PyExc_TypeError, "step(q, v, tau, h, d_first, d_time, k) takes 7 arguments");
    return nullptr;
  }
  const Model& m = *self->owner->model;
  Data& data = *self->data;
  const Py_ssize_t nq = m.nq, n = m.nv;
  const double h = PyFloat_AsDouble(args[3]);
  if (h == -1.0 && PyErr_Occurred()) return nullptr;
  Buffer q_b, v_b, tau_b, first_b, time_b, k_b;
  const bool forced = args[6] != Py_None, has_first = args[4] != Py_None,
             has_time = args[5] != Py_None;
  if (!q_b.take_vector(args[0], nq) || !v_b.take_vector(args[1], n) ||
      !tau_b.take_vector(args[2], n) || (forced && !k_b.take_vector(args[6], n)) ||
      (has_first && !first_b.take_vector(args[4], n)) ||
      (has_time && !time_b.take(args[5], 3 * n)))
    Py_RETURN_NONE;
  using Vec = Eigen::Map<const Eigen::VectorXd>;
  const Vec q(q_b.doubles(), nq), v(v_b.doubles(), n), tau(tau_b.doubles(), n);
  Eigen::VectorXd &q_s = *self->q_s, &v_s = *self->v_s, &v2 = *self->v2, &v3 = *self->v3;
  Eigen::VectorXd &a1 = *self->a1, &a2 = *self->a2, &a3 = *self->a3;
  Eigen::VectorXd &tau_d = *self->tau_d, &dq = *self->dq;
  static const int time_row[4] = {0, 1, 1, 2};

  // q̈ at one stage, from the state (qs, vs): ABA under τ plus the disturbance there.
  auto accel = [&](int stage, const auto& qs, const auto& vs) -> const Eigen::VectorXd& {
    if (!forced) {
      tau_d = tau;
    } else if (stage == 0 && has_first) {
      for (Py_ssize_t i = 0; i < n; ++i) tau_d[i] = tau[i] + first_b.doubles()[i];
    } else {  // as kernels.add_forcing: τ + d_t − k ∘ q̇
      const double* dt = has_time ? time_b.doubles() + time_row[stage] * n : nullptr;
      for (Py_ssize_t i = 0; i < n; ++i)
        tau_d[i] = tau[i] + (dt != nullptr ? dt[i] : 0.0) - k_b.doubles()[i] * vs[i];
    }
    pin::aba(m, data, qs, vs, tau_d);
    return data.ddq;
  };
  a1 = accel(0, q, v);
  dq = 0.5 * h * v;
  pin::integrate(m, q, dq, q_s);
  v2 = v + 0.5 * h * a1;
  a2 = accel(1, q_s, v2);
  dq = 0.5 * h * v2;
  pin::integrate(m, q, dq, q_s);
  v3 = v + 0.5 * h * a2;
  a3 = accel(2, q_s, v3);
  dq = h * v3;
  pin::integrate(m, q, dq, q_s);
  v_s = v + h * a3;
  const Eigen::VectorXd& a4 = accel(3, q_s, v_s);
  // the result, through scratch: q and v may be the result buffers
  dq = h / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v_s);
  pin::integrate(m, q, dq, q_s);
  v_s = v + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4);
  Eigen::Map<Eigen::VectorXd>(static_cast<double*>(self->out[0].buf), nq) = q_s;
  Eigen::Map<Eigen::VectorXd>(static_cast<double*>(self->out[1].buf), n) = v_s;
  const bool ok = q_s.allFinite() && (v_s.array().abs() <= self->velocity_bound).all();
  return PyBool_FromLong(ok);
}

PyMethodDef plant_methods[] = {
    {"step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(plant_step)),
     METH_FASTCALL,
     "step(q, v, tau, h, d_first, d_time, k) -> ok: one RK4 step of h [s] into the result "
     "buffers."},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject PlantType = {PyVarObject_HEAD_INIT(nullptr, 0)};

PyModuleDef moduledef = {PyModuleDef_HEAD_INIT, "absmc._native",
                         "Pinocchio's passes and a control step kernel in one compiled call.",
                         -1, nullptr};

// Fill in one of the module's types and make it ready; false with a Python error on failure.
template <typename Object>
bool ready_type(PyTypeObject& type, const char* name, const char* doc,
                int (*init)(Object*, PyObject*, PyObject*), void (*dealloc)(Object*),
                PyMethodDef* methods, PyGetSetDef* getset = nullptr) {
  type.tp_name = name;
  type.tp_doc = doc;
  type.tp_basicsize = sizeof(Object);
  type.tp_flags = Py_TPFLAGS_DEFAULT;
  type.tp_new = PyType_GenericNew;
  type.tp_init = reinterpret_cast<initproc>(init);
  type.tp_dealloc = reinterpret_cast<destructor>(dealloc);
  type.tp_methods = methods;
  type.tp_getset = getset;
  return PyType_Ready(&type) == 0;
}

}  // namespace

PyMODINIT_FUNC PyInit__native(void) {
  if (!ready_type(ModelType, "absmc._native.Model",
                  "A Pinocchio model rebuilt from absmc.compiled.bridge.flatten's arrays.", model_init,
                  model_dealloc, model_methods, model_getset) ||
      !ready_type(StepType, "absmc._native.Step",
                  "One control period: Pinocchio's passes and the law's kernel.", step_init,
                  step_dealloc, step_methods) ||
      !ready_type(PlantType, "absmc._native.Plant",
                  "The simulator's RK4 step with Pinocchio's ABA.", plant_init,
                  plant_dealloc, plant_methods))
    return nullptr;
  PyObject* mod = PyModule_Create(&moduledef);
  if (mod == nullptr) return nullptr;
  const std::pair<const char*, PyTypeObject*> types[] = {
      {"Model", &ModelType}, {"Step", &StepType}, {"Plant", &PlantType}};
  for (const auto& [name, type] : types) {
    Py_INCREF(type);
    if (PyModule_AddObject(mod, name, reinterpret_cast<PyObject*>(type)) < 0) {
      Py_DECREF(type);
      Py_DECREF(mod);
      return nullptr;
    }
  }
  return mod;
}
