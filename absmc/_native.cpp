// absmc._native: Pinocchio's passes and a control step's stages in one compiled call, and the
// simulator's RK4 step around Pinocchio's ABA (docs/design.md §8).
//
// From Python, one control step costs three calls into Pinocchio's bindings (CRBA, Coriolis
// matrix, gravity) and one into each compiled stage of the step; each crossing costs about
// as much as the small linear algebra behind it. Here a Step object runs the same three
// Pinocchio algorithms, instantiated from Pinocchio's headers, on its own model and data,
// then calls the stages of the law, the observer and the safety layer (numba cfuncs,
// absmc/compiled/pieces.py) through their C addresses: one Python call per control period.
//
// The model is rebuilt here from the numbers of the Python one (joint kinds, parents,
// placements, inertias, armature, gravity; absmc/compiled/bridge.py flattens it), so nothing of
// Pinocchio's binary interface crosses between this module and the `pin` package: the
// headers it was compiled with need not be those of the installed `pin`. The tests compare
// M, C and G with the Python bindings' on every arm absmc loads.

#define PY_SSIZE_T_CLEAN
#include <Python.h>

// Pinocchio's joint-torque regressor visits each joint with seven arguments; boost::fusion's
// invoke takes six by default (Pinocchio's own build raises the limit the same way).
#define BOOST_FUSION_INVOKE_MAX_ARITY 10
#define BOOST_FUSION_INVOKE_PROCEDURE_MAX_ARITY 10
#define BOOST_FUSION_INVOKE_FUNCTION_OBJECT_MAX_ARITY 10

#if __has_include(<pinocchio/multibody.hpp>)
#include <pinocchio/multibody.hpp>  // Pinocchio 4
#else
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>
#endif
#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/regressor.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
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

// A stage of a control period (absmc/compiled/pieces.py): (frame, own, q, q̇, q_d, q̇_d, q̈_d,
// M, C, G, nq, nv) -> int64. ``frame`` and ``own`` point to three buffers each (rows,
// matrices, scalars: the frame's, and the stage owner's; absmc/compiled/layout.py and each
// owner's file say what they hold, this module does not need to know). M and C are
// Pinocchio's column-major matrices.
using StageFn = std::int64_t (*)(double* const*, double* const*, const double*, const double*,
                                 const double*, const double*, const double*, const double*,
                                 const double*, const double*, std::int64_t, std::int64_t);

// The stages, in the order a period runs them, by the names Python gives them
// (absmc/compiled/pieces.py STAGES): start, law and commit are required.
enum Stage {
  START, GUARD, PREPARE, ESTIMATE, LAW, LAW_COMMIT, OBSERVER_COMMIT, COMMIT, SHAPE, HEDGE,
  N_STAGES
};
constexpr std::pair<const char*, Stage> STAGE_NAMES[] = {
    {"start", START}, {"guard", GUARD}, {"prepare", PREPARE}, {"estimate", ESTIMATE},
    {"law", LAW},
    {"law_commit", LAW_COMMIT}, {"observer_commit", OBSERVER_COMMIT}, {"commit", COMMIT},
    {"shape", SHAPE}, {"hedge", HEDGE}};
static_assert(sizeof(STAGE_NAMES) / sizeof(STAGE_NAMES[0]) == N_STAGES, "a name per stage");

// Joint kinds. Python names them by Pinocchio's short names (KIND_NAMES below;
// absmc/compiled/bridge.py's JOINT_KINDS lists the same names), never by number.
enum JointKind {
  RX, RY, RZ, REVOLUTE_UNALIGNED, RUBX, RUBY, RUBZ, REVOLUTE_UNBOUNDED_UNALIGNED,
  PX, PY, PZ, PRISMATIC_UNALIGNED, N_KINDS
};
constexpr std::pair<const char*, JointKind> KIND_NAMES[] = {
    {"JointModelRX", RX}, {"JointModelRY", RY}, {"JointModelRZ", RZ},
    {"JointModelRevoluteUnaligned", REVOLUTE_UNALIGNED}, {"JointModelRUBX", RUBX},
    {"JointModelRUBY", RUBY}, {"JointModelRUBZ", RUBZ},
    {"JointModelRevoluteUnboundedUnaligned", REVOLUTE_UNBOUNDED_UNALIGNED},
    {"JointModelPX", PX}, {"JointModelPY", PY}, {"JointModelPZ", PZ},
    {"JointModelPrismaticUnaligned", PRISMATIC_UNALIGNED}};
static_assert(sizeof(KIND_NAMES) / sizeof(KIND_NAMES[0]) == N_KINDS, "a name for every kind");

// The kind of Pinocchio short name ``name`` (a str), or N_KINDS (a Python error set when
// ``name`` is not a str).
JointKind kind_of(PyObject* name) {
  const char* text = PyUnicode_Check(name) ? PyUnicode_AsUTF8(name) : nullptr;
  for (const auto& [known, kind] : KIND_NAMES)
    if (text != nullptr && std::strcmp(text, known) == 0) return kind;
  return N_KINDS;
}

// Whether ``view`` holds native-order items of type ``code``: 'd' float64, 'q' int64 ('l' or
// 'q' on a 64-bit platform), 'i' int32.
bool holds(const Py_buffer& view, char code) {
  const char* f = view.format;
  if (f == nullptr) return false;
  if (f[0] == '<' || f[0] == '=' || f[0] == '@') ++f;
  if (f[0] == 0 || f[1] != 0) return false;
  switch (code) {
    case 'd': return f[0] == 'd' && view.itemsize == 8;
    case 'q': return (f[0] == 'l' || f[0] == 'q') && view.itemsize == 8;
    case 'i': return f[0] == 'i' && view.itemsize == 4;
    default: return false;
  }
}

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
    const bool ok = holds(view_, code) && view_.len == n * 8;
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
  if (!PyTuple_Check(kinds_o)) {
    PyErr_SetString(PyExc_ValueError, "absmc._native: kinds must be a tuple of joint names");
    return -1;
  }
  const Py_ssize_t nj = PyTuple_GET_SIZE(kinds_o);
  Buffer parents, axes, placements, inertias, gravity, armature;
  if (!take_or_raise(parents, parents_o, nj, "parents", 'q') ||
      !take_or_raise(axes, axes_o, 3 * nj, "axes") ||
      !take_or_raise(placements, placements_o, 12 * nj, "placements") ||
      !take_or_raise(inertias, inertias_o, 10 * nj, "inertias") ||
      !take_or_raise(gravity, gravity_o, 3, "gravity"))
    return -1;
  auto* model = new Model();
  try {
    for (Py_ssize_t i = 0; i < nj; ++i) {
      PyObject* name = PyTuple_GET_ITEM(kinds_o, i);
      const JointKind kind = kind_of(name);
      const std::int64_t parent = parents.longs()[i];
      if (kind == N_KINDS || parent < 0 || parent > i) {
        delete model;
        PyErr_Clear();
        PyErr_Format(PyExc_ValueError, "absmc._native: joint %zd has kind %R, parent %lld "
                     "(kinds: Pinocchio's short names this extension builds)", i + 1, name,
                     static_cast<long long>(parent));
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
  Data* data;               // this step's own workspace
  bool vector_space;        // z1 = q − q_d; else z1 = q ⊖ q_d (pin::difference) here
  double* z1;               // the frame's z1 row (nv values)
  std::int64_t nonfinite;   // the status of a period whose estimate or law is not finite
  StageFn stage[N_STAGES];  // nullptr: the stage is absent
  double* frame[3];         // the frame's buffers
  double* own[N_STAGES][3];  // each stage's owner's buffers
  std::vector<Py_buffer>* views;  // every buffer taken, held for the Step's lifetime
  // The Slotine–Li regressor Y(q, q̇, q̇_r, q̈_r) after ``prepare``, when a law asks for it:
  // q̇_r and q̈_r read from ``v_r`` and ``a_r`` (nv each), Y (nv × 10 bodies, column-major)
  // written to ``y`` (docs/design.md §12.9); zero, plus and minus: its three velocities.
  double *v_r, *a_r, *y;
  Eigen::VectorXd *zero, *plus, *minus;
};

void step_dealloc(StepObject* self) {
  if (self->views != nullptr) {
    for (Py_buffer& view : *self->views) PyBuffer_Release(&view);
  }
  delete self->views;
  delete self->data;
  delete self->zero;
  delete self->plus;
  delete self->minus;
  Py_XDECREF(self->owner);
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

// Take a writable, C-contiguous float64 buffer of ``obj`` into ``view``; false with a Python
// error set otherwise (``view`` then holds nothing).
bool take_writable(PyObject* obj, Py_buffer* view, const char* what) {
  if (PyObject_GetBuffer(obj, view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0)
    return false;
  if (!holds(*view, 'd')) {
    PyBuffer_Release(view);
    PyErr_Format(PyExc_ValueError, "absmc._native.Step: %s must hold float64 values", what);
    return false;
  }
  return true;
}

// The three buffers of the tuple ``buffers`` into ``out`` (held in self->views); false with a
// Python error set otherwise.
bool take_three(StepObject* self, PyObject* buffers, double** out, const char* what) {
  if (!PyTuple_Check(buffers) || PyTuple_GET_SIZE(buffers) != 3) {
    PyErr_Format(PyExc_ValueError, "absmc._native.Step: %s must be a tuple of 3 buffers", what);
    return false;
  }
  for (Py_ssize_t k = 0; k < 3; ++k) {
    Py_buffer view;
    if (!take_writable(PyTuple_GET_ITEM(buffers, k), &view, what)) return false;
    self->views->push_back(view);
    out[k] = static_cast<double*>(view.buf);
  }
  return true;
}

// The stage named ``name`` (a str), or N_STAGES with a Python error set.
Stage stage_of(PyObject* name) {
  const char* text = PyUnicode_Check(name) ? PyUnicode_AsUTF8(name) : nullptr;
  if (text != nullptr) {
    for (const auto& [known, stage] : STAGE_NAMES)
      if (std::strcmp(known, text) == 0) return stage;
  }
  PyErr_Format(PyExc_ValueError, "absmc._native.Step: no stage %R", name);
  return N_STAGES;
}

// Each entry of ``stages`` {name: (address, (rows, matrices, scalars))} into the Step.
bool take_stages(StepObject* self, PyObject* stages) {
  PyObject *name, *entry;
  Py_ssize_t pos = 0;
  while (PyDict_Next(stages, &pos, &name, &entry)) {
    const Stage stage = stage_of(name);
    if (stage == N_STAGES) return false;
    unsigned long long address;
    PyObject* buffers;
    if (!PyArg_ParseTuple(entry, "KO", &address, &buffers)) return false;
    if (address == 0) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Step: stage %R has address 0", name);
      return false;
    }
    self->stage[stage] = reinterpret_cast<StageFn>(static_cast<std::uintptr_t>(address));
    if (!take_three(self, buffers, self->own[stage], "every stage's buffers")) return false;
  }
  for (Stage required : {START, LAW, COMMIT}) {
    if (self->stage[required] == nullptr) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Step: stage '%s' is required",
                   STAGE_NAMES[required].first);
      return false;
    }
  }
  return true;
}

// The regressor's buffers (v_r, a_r, y) of ``buffers``: nv, nv and nv × 10 (njoints − 1)
// values; false with a Python error set otherwise.
bool take_regressor(StepObject* self, const Model& model, PyObject* buffers) {
  double* taken[3];
  if (!take_three(self, buffers, taken, "the regressor's buffers")) return false;
  const Py_ssize_t nv = model.nv, sizes[3] = {nv, nv, nv * 10 * (model.njoints - 1)};
  for (int k = 0; k < 3; ++k) {
    const Py_buffer& view = (*self->views)[self->views->size() - 3 + k];
    if (view.len != sizes[k] * 8) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Step: regressor buffer %d must hold %zd "
                   "values", k, sizes[k]);
      return false;
    }
  }
  self->v_r = taken[0];
  self->a_r = taken[1];
  self->y = taken[2];
  self->zero = new Eigen::VectorXd(Eigen::VectorXd::Zero(nv));
  self->plus = new Eigen::VectorXd(Eigen::VectorXd::Zero(nv));
  self->minus = new Eigen::VectorXd(Eigen::VectorXd::Zero(nv));
  return true;
}

// Y(q, q̇, q̇_r, q̈_r) θ = M q̈_r + C(q, q̇) q̇_r + G with C of Christoffel symbols, from Pinocchio's
// RNEA regressor Y_R(q, v, a) θ = M a + C(q, v) v + G: C(q, v) w is symmetric bilinear in
// (v, w), so C(q, q̇) q̇_r = ¼ [Y_R(q, q̇ + q̇_r, 0) − Y_R(q, q̇ − q̇_r, 0)] θ (docs/design.md §12.9).
void slotine_li_regressor(StepObject* self, const Model& m, Data& d,
                          const Eigen::Map<const Eigen::VectorXd>& qm,
                          const Eigen::Map<const Eigen::VectorXd>& vm) {
  const Eigen::Index nv = m.nv;
  const Eigen::Map<const Eigen::VectorXd> v_r(self->v_r, nv), a_r(self->a_r, nv);
  Eigen::Map<Eigen::MatrixXd> Y(self->y, nv, 10 * (m.njoints - 1));
  const Eigen::VectorXd& zero = *self->zero;
  *self->plus = vm + v_r;
  *self->minus = vm - v_r;
  Y = pin::computeJointTorqueRegressor(m, d, qm, zero, a_r);
  Y += 0.25 * pin::computeJointTorqueRegressor(m, d, qm, *self->plus, zero);
  Y -= 0.25 * pin::computeJointTorqueRegressor(m, d, qm, *self->minus, zero);
}

// Step(model, vector_space, z1, frame, stages, nonfinite[, regressor]): ``z1`` the frame's z1 row (nv
// values, written here when q is not in a vector space); ``frame`` the frame's three
// buffers; ``stages`` {name: (C address, the owner's three buffers)}; ``nonfinite`` the status
// of a period whose estimate or law is not finite. Buffer sizes are the Python owner's to check
// (absmc.compiled.compose.ComposedState.check_sizes).
int step_init(StepObject* self, PyObject* args, PyObject*) {
  PyObject *model_o, *z1_o, *frame_o, *stages_o, *regressor_o = Py_None;
  int vector_space;
  long long nonfinite;
  if (!PyArg_ParseTuple(args, "O!pOOO!L|O", &ModelType, &model_o, &vector_space, &z1_o,
                        &frame_o, &PyDict_Type, &stages_o, &nonfinite, &regressor_o))
    return -1;
  auto* owner = reinterpret_cast<ModelObject*>(model_o);
  if (!ready(owner)) return -1;
  if (self->owner != nullptr || self->views != nullptr) {
    PyErr_SetString(PyExc_TypeError, "absmc._native.Step is initialised once");
    return -1;
  }
  const Py_ssize_t nv = owner->model->nv;
  self->views = new std::vector<Py_buffer>();
  self->views->reserve(3 * (N_STAGES + 2));
  Py_buffer z1;
  if (!take_writable(z1_o, &z1, "z1")) return -1;
  self->views->push_back(z1);
  if (z1.len != nv * 8) {
    PyErr_Format(PyExc_ValueError, "absmc._native.Step: z1 must hold %zd values", nv);
    return -1;  // step_dealloc releases what was taken
  }
  self->z1 = static_cast<double*>(z1.buf);
  if (!take_three(self, frame_o, self->frame, "the frame") || !take_stages(self, stages_o))
    return -1;
  if (regressor_o != Py_None && !take_regressor(self, *owner->model, regressor_o)) return -1;
  Py_INCREF(model_o);
  self->owner = owner;
  self->data = new Data(*owner->model);
  self->vector_space = vector_space != 0;
  self->nonfinite = nonfinite;
  return 0;
}

// One control period of a Step at (q, q̇) against (q_d, q̇_d, q̈_d), every pointer to a vector
// of the model's size: q ⊖ q_d when q is not in a vector space, Pinocchio's three passes,
// then the stages (absmc/compiled/compose.py run_stages runs the same sequence from Python):
// start (a status other than 0 ends the period); guard (its fault torque ends it); prepare
// and the regressor a law asks for; estimate and law, nothing committed unless both are
// finite; the commits; shape; hedge.
std::int64_t step_compute(StepObject* self, const double* q, const double* v, const double* q_d,
                          const double* v_d, const double* a_d) {
  const Model& m = *self->owner->model;
  Data& d = *self->data;
  const Eigen::Map<const Eigen::VectorXd> qm(q, m.nq), vm(v, m.nv);
  if (!self->vector_space) {
    const Eigen::Map<const Eigen::VectorXd> q_dm(q_d, m.nq);
    Eigen::Map<Eigen::VectorXd> z1(self->z1, m.nv);
    pin::difference(m, q_dm, qm, z1);
  }
  pin::crba(m, d, qm);
  pin::computeCoriolisMatrix(m, d, qm, vm);
  pin::computeGeneralizedGravity(m, d, qm);
  const double *M = d.M.data(), *C = d.C.data(), *G = d.g.data();
  auto run = [&](Stage stage) {
    return self->stage[stage](self->frame, self->own[stage], q, v, q_d, v_d, a_d, M, C, G,
                              m.nq, m.nv);
  };
  const std::int64_t status = run(START);
  if (status != 0) return status;
  if (self->stage[GUARD] != nullptr && run(GUARD) != 0) return 0;
  if (self->stage[PREPARE] != nullptr) run(PREPARE);
  if (self->y != nullptr) slotine_li_regressor(self, m, d, qm, vm);
  bool ok = self->stage[ESTIMATE] == nullptr || run(ESTIMATE) != 0;
  ok = run(LAW) != 0 && ok;
  if (!ok) return self->nonfinite;
  for (Stage stage : {LAW_COMMIT, OBSERVER_COMMIT, COMMIT, SHAPE, HEDGE})
    if (self->stage[stage] != nullptr) run(stage);
  return 0;
}

// Step.run(q, v, q_d, v_d, a_d) -> status: the period's (0 OK, else its start's or
// ``nonfinite``), or −1 when an input is not a C-contiguous float64 vector of the model's size
// (nothing computed).
PyObject* step_run(StepObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (self->owner == nullptr) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Step was not initialised");
    return nullptr;
  }
  if (nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "run(q, v, q_d, v_d, a_d) takes 5 arrays");
    return nullptr;
  }
  const Py_ssize_t nq = self->owner->model->nq, nv = self->owner->model->nv;
  Buffer q, v, q_d, v_d, a_d;
  if (!q.take_vector(args[0], nq) || !v.take_vector(args[1], nv) ||
      !q_d.take_vector(args[2], nq) || !v_d.take_vector(args[3], nv) ||
      !a_d.take_vector(args[4], nv))
    return PyLong_FromLong(-1);
  return PyLong_FromLongLong(
      step_compute(self, q.doubles(), v.doubles(), q_d.doubles(), v_d.doubles(), a_d.doubles()));
}

PyMethodDef step_methods[] = {
    {"run", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(step_run)),
     METH_FASTCALL,
     "run(q, v, q_d, v_d, a_d) -> status: Pinocchio's passes, then the step's stages."},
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

// One RK4 step of h [s] from (q, q̇) under the held τ into (q_out, q̇_out), which may be q and q̇
// themselves; whether the new state is finite with every |q̇_i| within the bound. The stage
// torques: τ when ``k`` is null (no disturbance); else τ + ``first`` at the first stage when
// it is given (the sample's whole disturbance), and τ + d_t − k ∘ q̇ at the others, d_t the
// row of ``time`` (3 × nv: t, t + h/2, t + h) for the stage time, or 0 without it.
bool rk4_step(PlantObject* self, const double* q_p, const double* v_p, const double* tau_p,
              double h, const double* first, const double* time, const double* k,
              double* q_out, double* v_out) {
  const Model& m = *self->owner->model;
  Data& data = *self->data;
  const Py_ssize_t nq = m.nq, n = m.nv;
  using Vec = Eigen::Map<const Eigen::VectorXd>;
  const Vec q(q_p, nq), v(v_p, n), tau(tau_p, n);
  Eigen::VectorXd &q_s = *self->q_s, &v_s = *self->v_s, &v2 = *self->v2, &v3 = *self->v3;
  Eigen::VectorXd &a1 = *self->a1, &a2 = *self->a2, &a3 = *self->a3;
  Eigen::VectorXd &tau_d = *self->tau_d, &dq = *self->dq;
  static const int time_row[4] = {0, 1, 1, 2};

  // q̈ at one stage, from the state (qs, vs): ABA under τ plus the disturbance there.
  auto accel = [&](int stage, const auto& qs, const auto& vs) -> const Eigen::VectorXd& {
    if (k == nullptr) {
      tau_d = tau;
    } else if (stage == 0 && first != nullptr) {
      for (Py_ssize_t i = 0; i < n; ++i) tau_d[i] = tau[i] + first[i];
    } else {  // as kernels.add_forcing: τ + d_t − k ∘ q̇
      const double* dt = time != nullptr ? time + time_row[stage] * n : nullptr;
      for (Py_ssize_t i = 0; i < n; ++i)
        tau_d[i] = tau[i] + (dt != nullptr ? dt[i] : 0.0) - k[i] * vs[i];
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
  Eigen::Map<Eigen::VectorXd>(q_out, nq) = q_s;
  Eigen::Map<Eigen::VectorXd>(v_out, n) = v_s;
  return q_s.allFinite() && (v_s.array().abs() <= self->velocity_bound).all();
}

// Plant.step(q, v, tau, h, d_first, d_time, k) -> ok, or None when an input is not a
// C-contiguous float64 array of its size (nothing computed): rk4_step into the result
// buffers. d_first (nv,): the whole disturbance at the first stage, or None; d_time (3, nv):
// its time-only part at t, t + h/2, t + h, or None; k (nv,): viscous friction −k ∘ q̇, or None
// for no disturbance at all. q and v may be the result buffers themselves.
PyObject* plant_step(PlantObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (self->owner == nullptr) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Plant was not initialised");
    return nullptr;
  }
  if (nargs != 7) {
    PyErr_SetString(PyExc_TypeError, "step(q, v, tau, h, d_first, d_time, k) takes 7 arguments");
    return nullptr;
  }
  const Py_ssize_t nq = self->owner->model->nq, n = self->owner->model->nv;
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
  const bool ok = rk4_step(
      self, q_b.doubles(), v_b.doubles(), tau_b.doubles(), h,
      forced && has_first ? first_b.doubles() : nullptr, has_time ? time_b.doubles() : nullptr,
      forced ? k_b.doubles() : nullptr, static_cast<double*>(self->out[0].buf),
      static_cast<double*>(self->out[1].buf));
  return PyBool_FromLong(ok);
}

PyMethodDef plant_methods[] = {
    {"step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(plant_step)),
     METH_FASTCALL,
     "step(q, v, tau, h, d_first, d_time, k) -> ok: one RK4 step of h [s] into the result "
     "buffers."},
    {nullptr, nullptr, 0, nullptr}};

PyTypeObject PlantType = {PyVarObject_HEAD_INIT(nullptr, 0)};

// ------------------------------------------------------------------------------ MuJoCo
// MuJoCo is reached through the C addresses of mj_step and of its thread-local log-handler
// hook that the Python side finds in the mujoco package's library
// (absmc/plants/mujoco_private.py): no MuJoCo header or library is needed to build this module.

// MuJoCo's mjLogMessage (mjtype.h, MuJoCo 4): what its log handler receives.
struct MjLogMessage {
  int level;  // mjtLogLevel: 3 is mjLOG_ERROR
  int topic;
  char subject[1024];
  const char* body;
  const char* func;
  const char* file;
  int line;
  int timestamp;
};
using MjLogHandler = void (*)(const MjLogMessage*);
using MjStep = void (*)(const void*, void*);
using MjSetTlsLogHandler = MjLogHandler (*)(MjLogHandler);
constexpr int MJ_LOG_WARNING = 2, MJ_LOG_ERROR = 3;

// A MuJoCo error (mju_error) inside mj_step returns to mujoco_steps by longjmp, as the mujoco
// package's own bindings do: MuJoCo's default would print the error and exit the process.
// A warning goes to the thread's handler in place (absmc/plants/mujoco_log.py's, which keeps
// it), never to MuJoCo's default one (which appends it to MUJOCO_LOG.TXT in the working
// directory), and sets mj_warned: the period ends refused. Info and debug messages are dropped.
thread_local std::jmp_buf mj_jump;
thread_local char mj_error_text[1100];
thread_local MjLogHandler mj_forward = nullptr;
thread_local bool mj_warned = false;

void on_mujoco_log(const MjLogMessage* msg) {
  if (msg->level != MJ_LOG_ERROR) {
    if (msg->level == MJ_LOG_WARNING) {
      mj_warned = true;
      if (mj_forward != nullptr) mj_forward(msg);
    }
    return;
  }
  std::snprintf(mj_error_text, sizeof(mj_error_text), "%s%s%s",
                msg->func != nullptr ? msg->func : "", msg->func != nullptr ? ": " : "",
                msg->subject);
  std::longjmp(mj_jump, 1);
}

struct MujocoFunctions {
  MjStep step;
  MjSetTlsLogHandler set_tls;
};

// ``n`` MuJoCo steps; false after a MuJoCo error (its text in mj_error_text). No object in this
// frame has a destructor: an error comes back here by longjmp.
bool mujoco_steps(const MujocoFunctions& f, const void* m, void* d, int n) {
  const MjLogHandler previous = f.set_tls(&on_mujoco_log);
  const MjLogHandler forward = mj_forward;
  mj_forward = previous;
  bool ok = true;
  if (setjmp(mj_jump) == 0) {
    for (int i = 0; i < n; ++i) f.step(m, d);
  } else {
    ok = false;
  }
  mj_forward = forward;
  f.set_tls(previous);
  return ok;
}


// ------------------------------------------------------------------------------ Loop
// simulate()'s periods in one compiled call, on a plant that exports a compiled step
// (absmc/plants/compiled_loop.py; docs/design.md §8.7): per period, the sample's record, the
// controller's Step, then the plant's period: for the Pinocchio plant its saturation and
// `substeps` rk4_step calls (the Plant above), for a MuJoCo plant its ranges, the held torque
// and disturbance as generalised force or actuator control, MuJoCo's steps and the state
// read back and checked. The arithmetic is the Python loop's (absmc/simulate.py,
// absmc/plants/pinocchio.py and absmc/plants/mujoco.py), term for term.

// The plant a Loop steps, and the plant a loop buffer belongs to (ANY: every plant's).
enum LoopPlant { ANY, MUJOCO, RK4 };

// The loop's buffers. Python passes them by name (LOOP_BUFFERS below: absmc/plants/
// compiled_loop.py's and its plants' dicts), never by position; this enum only numbers them
// inside this file. float64 unless said, each may be None where marked (optional).
enum LoopBuffer {
  // MuJoCo's mjData (views): qpos, qvel, qfrc_applied, ctrl, qfrc_actuator, the warning
  // counts (int32)
  L_QPOS, L_QVEL, L_QFRC_APPLIED, L_CTRL, L_QFRC_ACTUATOR, L_WARNINGS,
  // index maps (int64): controller q index and qpos address of the plain joints, of the
  // continuous joints (cos index; sin is next), MuJoCo dof of each velocity, the joints with
  // a torque actuator and their ctrl index, the warning counts that end the run (all)
  L_PLAIN_Q, L_PLAIN_ADR, L_COS_Q, L_CONT_ADR, L_DOF, L_MOTOR_JOINT, L_MOTOR_CTRL, L_WATCHED,
  // the MuJoCo plant's ranges (nv): 1/(gear·gain), ctrl range, gain, force range, gear,
  // actuator force range
  L_INV_SCALE, L_CTRL_LO, L_CTRL_HI, L_GAIN, L_FORCE_LO, L_FORCE_HI, L_GEAR, L_ACT_LO, L_ACT_HI,
  // the Pinocchio plant's effort limits (nv, optional: none)
  L_LIMIT,
  // the disturbance (optional): viscous k (nv); for MuJoCo its time-only part at the samples
  // (rows, nv) and its mean over each substep (periods, substeps, nv; none: τ held over the
  // period); for the Pinocchio plant the time-only part comes with each run() call
  L_VISCOUS, L_D_SAMPLE, L_D_MEAN,
  // the reference at the samples: q_d (rows, nq), q̇_d, q̈_d (rows, nv)
  L_Q_REF, L_V_REF, L_A_REF,
  // the records (rows, nq or nv): q, q̇, τ, applied τ, d (optional), d̂, D̂ (optional), and
  // (optional) p = M q̇ and β = Cᵀ q̇ − G of the controller's model at the sample
  L_REC_Q, L_REC_V, L_REC_TAU, L_REC_APPLIED, L_REC_D, L_REC_DHAT, L_REC_DHAT2, L_REC_P,
  L_REC_BETA,
  // the controller's state (views): τ, the applied-torque input (nv), its scalars cs and the
  // safety scalars ss; its d̂ and D̂ (optional)
  L_TAU, L_APPLIED_IN, L_CS, L_SS, L_DHAT, L_DHAT2,
  // the plant's state buffers: q (nq), q̇ (nv), the applied τ (nv)
  L_PLANT_Q, L_PLANT_V, L_PLANT_APPLIED,
  // the sensor (absmc/sensors.py SensorStream; optional: the exact state): the q indices
  // rounded to encoder steps (int64) and their steps, the noise on q and on q̇ (rows, nv)
  L_QUANTISED, L_RESOLUTION, L_NOISE_Q, L_NOISE_V,
  N_LOOP_BUFFERS
};

// Each buffer's name, as Python passes it, its element type ('d' float64, 'q' int64, 'i'
// int32) and the plant it belongs to; every LoopBuffer once (checked when this file compiles).
struct LoopBufferName {
  LoopBuffer which;
  const char* name;
  char code;
  LoopPlant plant;
};
constexpr LoopBufferName LOOP_BUFFERS[] = {
    {L_QPOS, "qpos", 'd', MUJOCO}, {L_QVEL, "qvel", 'd', MUJOCO},
    {L_QFRC_APPLIED, "qfrc_applied", 'd', MUJOCO}, {L_CTRL, "ctrl", 'd', MUJOCO},
    {L_QFRC_ACTUATOR, "qfrc_actuator", 'd', MUJOCO}, {L_WARNINGS, "warnings", 'i', MUJOCO},
    {L_PLAIN_Q, "plain_q", 'q', MUJOCO}, {L_PLAIN_ADR, "plain_adr", 'q', MUJOCO},
    {L_COS_Q, "cos_q", 'q', MUJOCO}, {L_CONT_ADR, "cont_adr", 'q', MUJOCO},
    {L_DOF, "dof", 'q', MUJOCO}, {L_MOTOR_JOINT, "motor_joint", 'q', MUJOCO},
    {L_MOTOR_CTRL, "motor_ctrl", 'q', MUJOCO}, {L_WATCHED, "watched", 'q', MUJOCO},
    {L_INV_SCALE, "inv_scale", 'd', MUJOCO}, {L_CTRL_LO, "ctrl_lo", 'd', MUJOCO},
    {L_CTRL_HI, "ctrl_hi", 'd', MUJOCO}, {L_GAIN, "gain", 'd', MUJOCO},
    {L_FORCE_LO, "force_lo", 'd', MUJOCO}, {L_FORCE_HI, "force_hi", 'd', MUJOCO},
    {L_GEAR, "gear", 'd', MUJOCO}, {L_ACT_LO, "act_lo", 'd', MUJOCO},
    {L_ACT_HI, "act_hi", 'd', MUJOCO}, {L_LIMIT, "limit", 'd', RK4},
    {L_VISCOUS, "viscous", 'd', ANY}, {L_D_SAMPLE, "d_sample", 'd', MUJOCO},
    {L_D_MEAN, "d_mean", 'd', MUJOCO},
    {L_Q_REF, "q_ref", 'd', ANY}, {L_V_REF, "v_ref", 'd', ANY}, {L_A_REF, "a_ref", 'd', ANY},
    {L_REC_Q, "rec_q", 'd', ANY}, {L_REC_V, "rec_v", 'd', ANY}, {L_REC_TAU, "rec_tau", 'd', ANY},
    {L_REC_APPLIED, "rec_applied", 'd', ANY}, {L_REC_D, "rec_d", 'd', ANY},
    {L_REC_DHAT, "rec_dhat", 'd', ANY}, {L_REC_DHAT2, "rec_Dhat", 'd', ANY},
    {L_REC_P, "rec_p", 'd', ANY}, {L_REC_BETA, "rec_beta", 'd', ANY},
    {L_TAU, "tau", 'd', ANY}, {L_APPLIED_IN, "applied_in", 'd', ANY}, {L_CS, "cs", 'd', ANY},
    {L_SS, "ss", 'd', ANY}, {L_DHAT, "dhat", 'd', ANY}, {L_DHAT2, "Dhat", 'd', ANY},
    {L_PLANT_Q, "plant_q", 'd', ANY}, {L_PLANT_V, "plant_v", 'd', ANY},
    {L_PLANT_APPLIED, "plant_applied", 'd', ANY}, {L_QUANTISED, "quantised", 'q', ANY},
    {L_RESOLUTION, "resolution", 'd', ANY}, {L_NOISE_Q, "noise_q", 'd', ANY},
    {L_NOISE_V, "noise_v", 'd', ANY}};
static_assert(sizeof(LOOP_BUFFERS) / sizeof(LOOP_BUFFERS[0]) == N_LOOP_BUFFERS,
              "a name for every loop buffer");

// The name of buffer ``which`` (for messages).
const char* loop_name(int which) {
  for (const LoopBufferName& b : LOOP_BUFFERS)
    if (b.which == which) return b.name;
  return "?";
}

// Whether LOOP_BUFFERS names every LoopBuffer exactly once.
constexpr bool loop_names_ok() {
  bool seen[N_LOOP_BUFFERS] = {};
  for (const LoopBufferName& b : LOOP_BUFFERS) {
    if (seen[b.which]) return false;
    seen[b.which] = true;
  }
  return true;
}
static_assert(loop_names_ok(), "every loop buffer named once");

// Whether buffer ``b`` belongs to a loop on ``plant``.
bool loop_takes(const LoopBufferName& b, LoopPlant plant) {
  return b.plant == ANY || b.plant == plant;
}

// A key of ``buffers`` that is not the name of a buffer of a loop on ``plant``, or nullptr.
PyObject* loop_unknown(PyObject* buffers, LoopPlant plant) {
  PyObject *key, *value;
  Py_ssize_t pos = 0;
  while (PyDict_Next(buffers, &pos, &key, &value)) {
    const char* name = PyUnicode_Check(key) ? PyUnicode_AsUTF8(key) : nullptr;
    bool known = false;
    for (const LoopBufferName& b : LOOP_BUFFERS)
      known = known || (name != nullptr && loop_takes(b, plant) && std::strcmp(name, b.name) == 0);
    if (!known) return key;
  }
  return nullptr;
}

// Why run() returned (absmc/plants/compiled_loop.py's names).
enum LoopStop { DONE, PYTHON_SAMPLE, FAULTED, BAD_PERIOD, MUJOCO_ERROR, BAD_TORQUE };

// Largest |applied − sent| of an actuator's torque, relative to |sent| + 1 N·m
// (absmc/plants/mujoco.py's APPLIED_TOLERANCE).
constexpr double APPLIED_TOLERANCE = 1e-9;

struct LoopObject {
  PyObject_HEAD
  StepObject* step;
  LoopPlant plant;
  PlantObject* rk4;    // the Pinocchio plant's RK4 step (held), or nullptr
  PyObject* mj_model;  // the mujoco.MjModel and MjData the addresses are of (held), or nullptr
  PyObject* mj_data;
  const void* m;
  void* d;
  MujocoFunctions f;
  std::vector<Py_buffer>* views;
  std::vector<bool>* held;
  void* buf[N_LOOP_BUFFERS];
  Py_ssize_t len[N_LOOP_BUFFERS];  // items of each buffer (0 for None)
  Py_ssize_t nq, nv, rows, substeps, n_plain, n_cont, n_motor, n_watched, cs_applied, ss_fault;
  Py_ssize_t delay, n_quantised;  // the sensor's delay [periods] and its quantised coordinates
  bool feed_applied, limited, sensed;  // sensed: the controller reads a measurement
  double velocity_bound, dt;
  // the Pinocchio plant's time-only disturbance at each substep's three stage times
  // (periods block_first … block_first + block_n − 1, substeps, 3, nv) during a run(), or null
  const double* block;
  Py_ssize_t block_first, block_n;
};

void loop_dealloc(LoopObject* self) {
  if (self->views != nullptr) {
    for (std::size_t k = 0; k < self->views->size(); ++k)
      if ((*self->held)[k]) PyBuffer_Release(&(*self->views)[k]);
  }
  delete self->views;
  delete self->held;
  Py_XDECREF(reinterpret_cast<PyObject*>(self->step));
  Py_XDECREF(reinterpret_cast<PyObject*>(self->rk4));
  Py_XDECREF(self->mj_model);
  Py_XDECREF(self->mj_data);
  Py_TYPE(self)->tp_free(reinterpret_cast<PyObject*>(self));
}

template <typename T>
T* loop_buf(const LoopObject* self, int which) {
  return static_cast<T*>(self->buf[which]);
}

// A buffer's wanted item count: ``n``, and whether it may be None.
struct Want {
  int which;
  Py_ssize_t n;
  bool optional;
};

// Whether each buffer of ``wants`` holds its count (or is None where optional); false with a
// Python error naming the first that does not.
bool loop_sizes(const LoopObject* self, const Want* wants, std::size_t n_wants) {
  for (std::size_t k = 0; k < n_wants; ++k) {
    const Want& w = wants[k];
    const bool none = self->buf[w.which] == nullptr;
    if ((none && !w.optional) || (!none && self->len[w.which] != w.n)) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Loop: buffer '%s' holds %zd values, "
                   "not %zd", loop_name(w.which), self->len[w.which], w.n);
      return false;
    }
  }
  return true;
}

// The buffers every loop has: their sizes and which come in pairs.
bool loop_check_common(const LoopObject* self) {
  const Py_ssize_t nq = self->nq, nv = self->nv, rows = self->rows;
  const Want wants[] = {
      {L_VISCOUS, nv, true}, {L_Q_REF, rows * nq, false},
      {L_V_REF, rows * nv, false}, {L_A_REF, rows * nv, false}, {L_REC_Q, rows * nq, false},
      {L_REC_V, rows * nv, false}, {L_REC_TAU, rows * nv, false},
      {L_REC_APPLIED, rows * nv, false}, {L_REC_D, rows * nv, true},
      {L_REC_DHAT, rows * nv, true}, {L_REC_DHAT2, rows * nv, true},
      {L_REC_P, rows * nv, true}, {L_REC_BETA, rows * nv, true}, {L_TAU, nv, false},
      {L_APPLIED_IN, nv, false}, {L_DHAT, nv, true}, {L_DHAT2, nv, true},
      {L_PLANT_Q, nq, false}, {L_PLANT_V, nv, false}, {L_PLANT_APPLIED, nv, false},
      {L_RESOLUTION, self->n_quantised, true}, {L_NOISE_Q, rows * nv, true},
      {L_NOISE_V, rows * nv, true}};
  if (!loop_sizes(self, wants, sizeof(wants) / sizeof(wants[0]))) return false;
  const std::int64_t* quantised = loop_buf<std::int64_t>(self, L_QUANTISED);
  for (Py_ssize_t i = 0; i < self->n_quantised; ++i) {
    if (quantised[i] < 0 || quantised[i] >= nq) {
      PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: a quantised index out of range");
      return false;
    }
  }
  const bool pairs = (self->buf[L_REC_DHAT] == nullptr) == (self->buf[L_DHAT] == nullptr) &&
                     (self->buf[L_REC_DHAT2] == nullptr) == (self->buf[L_DHAT2] == nullptr) &&
                     (self->buf[L_REC_P] == nullptr) == (self->buf[L_REC_BETA] == nullptr) &&
                     (self->buf[L_REC_D] == nullptr) == (self->buf[L_VISCOUS] == nullptr) &&
                     (self->buf[L_QUANTISED] == nullptr) == (self->buf[L_RESOLUTION] == nullptr);
  // the momentum records are of the true state, which a sensed step does not see
  const bool momentum_ok = !self->sensed || self->buf[L_REC_P] == nullptr;
  if (!pairs || !momentum_ok || self->delay < 0 || self->delay >= rows || self->cs_applied < 0 || self->cs_applied >= self->len[L_CS] ||
      self->ss_fault < 0 || self->ss_fault >= self->len[L_SS]) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: inconsistent optional buffers");
    return false;
  }
  return true;
}

// The Pinocchio plant's buffers and its model's sizes against the controller's.
bool loop_check_rk4(const LoopObject* self) {
  const Want wants[] = {{L_LIMIT, self->nv, true}};
  if (!loop_sizes(self, wants, 1)) return false;
  const Model& plant = *self->rk4->owner->model;
  if (plant.nq != self->nq || plant.nv != self->nv ||
      self->limited != (self->buf[L_LIMIT] != nullptr) || !(self->dt > 0.0)) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: the plant's sizes, limits or period "
                    "do not fit the controller's");
    return false;
  }
  return true;
}

// The MuJoCo plant's buffers, and every index against the arrays it indexes: an index out of
// range would make run() write outside them.
bool loop_check_mujoco(LoopObject* self) {
  const Py_ssize_t nq = self->nq, nv = self->nv, rows = self->rows, periods = rows - 1;
  const Py_ssize_t nqpos = self->len[L_QPOS], nqvel = self->len[L_QVEL];
  const Want wants[] = {
      {L_QFRC_APPLIED, nqvel, false}, {L_QFRC_ACTUATOR, nqvel, false},
      {L_PLAIN_Q, self->n_plain, true}, {L_PLAIN_ADR, self->n_plain, true},
      {L_CONT_ADR, self->n_cont, true}, {L_DOF, nv, false},
      {L_MOTOR_CTRL, self->n_motor, true}, {L_INV_SCALE, nv, false}, {L_CTRL_LO, nv, false},
      {L_CTRL_HI, nv, false}, {L_GAIN, nv, false}, {L_FORCE_LO, nv, false},
      {L_FORCE_HI, nv, false}, {L_GEAR, nv, false}, {L_ACT_LO, nv, false},
      {L_ACT_HI, nv, false}, {L_D_SAMPLE, rows * nv, true},
      {L_D_MEAN, periods * self->substeps * nv, true}};
  if (!loop_sizes(self, wants, sizeof(wants) / sizeof(wants[0]))) return false;
  auto within = [&](int which, Py_ssize_t n, Py_ssize_t bound) {
    const std::int64_t* x = loop_buf<std::int64_t>(self, which);
    for (Py_ssize_t i = 0; i < n; ++i)
      if (x[i] < 0 || x[i] >= bound) return false;
    return true;
  };
  if (self->len[L_MOTOR_JOINT] != self->n_motor || self->len[L_COS_Q] != self->n_cont ||
      self->len[L_WATCHED] != self->n_watched ||
      !within(L_PLAIN_Q, self->n_plain, nq) || !within(L_PLAIN_ADR, self->n_plain, nqpos) ||
      !within(L_COS_Q, self->n_cont, nq - 1) || !within(L_CONT_ADR, self->n_cont, nqpos) ||
      !within(L_DOF, nv, nqvel) || !within(L_MOTOR_JOINT, self->n_motor, nv) ||
      !within(L_MOTOR_CTRL, self->n_motor, self->len[L_CTRL]) ||
      !within(L_WATCHED, self->n_watched, self->len[L_WARNINGS]) ||
      self->n_plain + 2 * self->n_cont != nq) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: inconsistent index maps");
    return false;
  }
  return true;
}

// The plant argument of Loop(): a Plant (the Pinocchio plant's RK4 step), or the tuple
// ((mj_step, _mjPRIVATE_setTlsLogHandler), mj_model, mj_data, (mjModel*, mjData*)) of C
// addresses and the objects they are of. False with a Python error set otherwise.
bool loop_take_plant(LoopObject* self, PyObject* plant) {
  if (PyObject_TypeCheck(plant, &PlantType)) {
    auto* rk4 = reinterpret_cast<PlantObject*>(plant);
    if (rk4->owner == nullptr) {
      PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: the Plant was not initialised");
      return false;
    }
    Py_INCREF(plant);
    self->rk4 = rk4;
    self->plant = RK4;
    return true;
  }
  PyObject *model_o, *data_o;
  unsigned long long fn_step, fn_set, m_addr, d_addr;
  if (!PyArg_ParseTuple(plant, "(KK)OO(KK)", &fn_step, &fn_set, &model_o, &data_o, &m_addr,
                        &d_addr))
    return false;
  if (fn_step == 0 || fn_set == 0 || m_addr == 0 || d_addr == 0) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: bad MuJoCo addresses");
    return false;
  }
  Py_INCREF(model_o);
  self->mj_model = model_o;
  Py_INCREF(data_o);
  self->mj_data = data_o;
  self->m = reinterpret_cast<const void*>(static_cast<std::uintptr_t>(m_addr));
  self->d = reinterpret_cast<void*>(static_cast<std::uintptr_t>(d_addr));
  self->f = {reinterpret_cast<MjStep>(static_cast<std::uintptr_t>(fn_step)),
             reinterpret_cast<MjSetTlsLogHandler>(static_cast<std::uintptr_t>(fn_set))};
  self->plant = MUJOCO;
  return true;
}

// Every buffer of the loop's plant from the dict ``buffers`` (each name of LOOP_BUFFERS that
// belongs to it, and no other): held, with its item count. False with a Python error set.
bool loop_take_buffers(LoopObject* self, PyObject* buffers) {
  if (PyObject* unknown = loop_unknown(buffers, self->plant)) {  // a missing one is named below
    PyErr_Clear();
    PyErr_Format(PyExc_ValueError, "absmc._native.Loop: no buffer is named %R", unknown);
    return false;
  }
  self->views = new std::vector<Py_buffer>(N_LOOP_BUFFERS);
  self->held = new std::vector<bool>(N_LOOP_BUFFERS, false);
  for (const LoopBufferName& b : LOOP_BUFFERS) {
    const int k = b.which;
    self->buf[k] = nullptr;
    self->len[k] = 0;
    if (!loop_takes(b, self->plant)) continue;
    PyObject* obj = PyDict_GetItemString(buffers, b.name);  // borrowed
    if (obj == nullptr) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Loop: no buffer '%s'", b.name);
      return false;
    }
    if (obj == Py_None) continue;
    Py_buffer& view = (*self->views)[k];
    if (PyObject_GetBuffer(obj, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0)
      return false;  // loop_dealloc releases what was taken
    (*self->held)[k] = true;
    if (!holds(view, b.code)) {
      PyErr_Format(PyExc_ValueError, "absmc._native.Loop: buffer '%s' has the wrong type",
                   b.name);
      return false;
    }
    self->buf[k] = view.buf;
    self->len[k] = view.len / view.itemsize;
  }
  return true;
}

// Loop(step, plant, buffers, sizes, velocity_bound, dt): ``plant`` as loop_take_plant takes it;
// ``buffers`` a dict of every LOOP_BUFFERS name of that plant (no other); ``sizes`` (rows,
// substeps, feed_applied, limited, cs_applied, ss_fault, delay): samples recorded, the plant's
// steps per period, whether the observer takes the applied τ after a clipped period, whether
// the plant limits τ, the indices of the applied-torque flag in cs and of the fault in ss,
// and the sensor's delay [periods]; ``dt`` the control period h [s].
int loop_init(LoopObject* self, PyObject* args, PyObject*) {
  PyObject *step_o, *plant_o, *buffers_o;
  Py_ssize_t rows, substeps, cs_applied, ss_fault, delay;
  int feed, limited;
  double bound, dt;
  if (!PyArg_ParseTuple(args, "O!OO!(nnppnnn)dd", &StepType, &step_o, &plant_o, &PyDict_Type,
                        &buffers_o, &rows, &substeps, &feed, &limited, &cs_applied, &ss_fault,
                        &delay, &bound, &dt))
    return -1;
  if (self->step != nullptr) {
    PyErr_SetString(PyExc_TypeError, "absmc._native.Loop is initialised once");
    return -1;
  }
  auto* step = reinterpret_cast<StepObject*>(step_o);
  if (step->owner == nullptr || rows < 2 || substeps < 1) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop: an uninitialised Step or bad sizes");
    return -1;
  }
  Py_INCREF(step_o);
  self->step = step;
  if (!loop_take_plant(self, plant_o) || !loop_take_buffers(self, buffers_o)) return -1;
  const Model& model = *step->owner->model;
  self->nq = model.nq;
  self->nv = model.nv;
  self->rows = rows;
  self->substeps = substeps;
  self->n_plain = self->len[L_PLAIN_Q];
  self->n_cont = self->len[L_CONT_ADR];
  self->n_motor = self->len[L_MOTOR_CTRL];
  self->n_watched = self->len[L_WATCHED];
  self->n_quantised = self->len[L_QUANTISED];
  self->delay = delay;
  self->sensed = delay > 0 || self->n_quantised > 0 || self->buf[L_NOISE_Q] != nullptr ||
                 self->buf[L_NOISE_V] != nullptr;
  self->cs_applied = cs_applied;
  self->ss_fault = ss_fault;
  self->feed_applied = feed != 0;
  self->limited = limited != 0;
  self->velocity_bound = bound;
  self->dt = dt;
  const bool ok = loop_check_common(self) &&
                  (self->plant == RK4 ? loop_check_rk4(self) : loop_check_mujoco(self));
  return ok ? 0 : -1;
}

// τ through the ctrl, force and actuator-force ranges into ``out``; whether any clipped
// (MujocoPlant._chain). Unclipped, ``out`` is τ itself.
bool mujoco_saturate(const LoopObject* self, const double* tau, double* out) {
  const Py_ssize_t nv = self->nv;
  const double *inv = loop_buf<double>(self, L_INV_SCALE), *gain = loop_buf<double>(self, L_GAIN),
               *gear = loop_buf<double>(self, L_GEAR);
  const double *c_lo = loop_buf<double>(self, L_CTRL_LO), *c_hi = loop_buf<double>(self, L_CTRL_HI);
  const double *f_lo = loop_buf<double>(self, L_FORCE_LO),
               *f_hi = loop_buf<double>(self, L_FORCE_HI);
  const double *a_lo = loop_buf<double>(self, L_ACT_LO), *a_hi = loop_buf<double>(self, L_ACT_HI);
  bool hit = false;
  auto clip = [&hit](double x, double lo, double hi) {
    const double y = x < lo ? lo : (x > hi ? hi : x);  // np.clip: max(lo, min(x, hi))
    hit = hit || y != x;
    return y;
  };
  for (Py_ssize_t i = 0; i < nv; ++i) {
    const double ctrl = clip(tau[i] * inv[i], c_lo[i], c_hi[i]);
    const double force = clip(gain[i] * ctrl, f_lo[i], f_hi[i]);
    out[i] = clip(gear[i] * force, a_lo[i], a_hi[i]);
  }
  if (!hit)
    for (Py_ssize_t i = 0; i < nv; ++i) out[i] = tau[i];
  return hit;
}

// The plant's state from MuJoCo's (qpos, qvel) (MujocoPlant._read_state) and whether it is
// good: no MuJoCo warning counted, finite, every |q̇_i| within the bound (MujocoPlant._check's
// tests).
bool mujoco_read_state(const LoopObject* self, double* q, double* v) {
  const double *qpos = loop_buf<double>(self, L_QPOS), *qvel = loop_buf<double>(self, L_QVEL);
  const std::int64_t *plain_q = loop_buf<std::int64_t>(self, L_PLAIN_Q),
                     *plain_adr = loop_buf<std::int64_t>(self, L_PLAIN_ADR),
                     *cos_q = loop_buf<std::int64_t>(self, L_COS_Q),
                     *cont_adr = loop_buf<std::int64_t>(self, L_CONT_ADR),
                     *dof = loop_buf<std::int64_t>(self, L_DOF),
                     *watched = loop_buf<std::int64_t>(self, L_WATCHED);
  for (Py_ssize_t i = 0; i < self->n_plain; ++i) q[plain_q[i]] = qpos[plain_adr[i]];
  for (Py_ssize_t i = 0; i < self->n_cont; ++i) {
    const double theta = qpos[cont_adr[i]];
    q[cos_q[i]] = std::cos(theta);
    q[cos_q[i] + 1] = std::sin(theta);
  }
  for (Py_ssize_t i = 0; i < self->nv; ++i) v[i] = qvel[dof[i]];
  const int* warnings = loop_buf<int>(self, L_WARNINGS);
  for (Py_ssize_t i = 0; i < self->n_watched; ++i)
    if (warnings[watched[i]] != 0) return false;
  double qq = 0.0;
  for (Py_ssize_t i = 0; i < self->nq; ++i) qq += q[i] * q[i];
  bool ok = std::isfinite(qq);
  for (Py_ssize_t i = 0; i < self->nv; ++i) ok = ok && std::abs(v[i]) <= self->velocity_bound;
  return ok;
}

// MuJoCo's period k under τ (MujocoPlant.advance): the ranges, the torque and disturbance into
// qfrc_applied or ctrl, the steps, the state read back into (q, q̇) and checked, the applied τ
// into ``applied`` (what MuJoCo applied, read back, for the actuated joints). DONE, BAD_PERIOD
// or MUJOCO_ERROR (LoopStop); ``saturated``: whether the ranges clipped τ. ``commanded`` and
// ``force``: scratch of nv values each.
int mujoco_period(LoopObject* self, Py_ssize_t k, const double* tau, double* q, double* v,
                  double* applied, bool* saturated, double* commanded, double* force) {
  const Py_ssize_t nv = self->nv, ns = self->substeps;
  double *qfrc = loop_buf<double>(self, L_QFRC_APPLIED), *ctrl = loop_buf<double>(self, L_CTRL);
  const double* qfrc_actuator = loop_buf<double>(self, L_QFRC_ACTUATOR);
  const std::int64_t *dof = loop_buf<std::int64_t>(self, L_DOF),
                     *motor_joint = loop_buf<std::int64_t>(self, L_MOTOR_JOINT),
                     *motor_ctrl = loop_buf<std::int64_t>(self, L_MOTOR_CTRL);
  const double *inv = loop_buf<double>(self, L_INV_SCALE),
               *d_mean = loop_buf<double>(self, L_D_MEAN);
  *saturated = self->limited && mujoco_saturate(self, tau, commanded);
  const double* out = *saturated ? commanded : tau;
  std::copy(out, out + nv, force);
  for (Py_ssize_t j = 0; j < self->n_motor; ++j) {
    const std::int64_t i = motor_joint[j];
    ctrl[motor_ctrl[j]] = out[i] * inv[i];
    force[i] = 0.0;
  }
  bool stepped = true;
  mj_warned = false;
  if (d_mean == nullptr) {
    for (Py_ssize_t i = 0; i < nv; ++i) qfrc[dof[i]] = force[i];
    stepped = mujoco_steps(self->f, self->m, self->d, static_cast<int>(ns));
  } else {
    for (Py_ssize_t s = 0; s < ns && stepped; ++s) {
      const double* mean = d_mean + (k * ns + s) * nv;
      for (Py_ssize_t i = 0; i < nv; ++i) qfrc[dof[i]] = force[i] + mean[i];
      stepped = mujoco_steps(self->f, self->m, self->d, 1);
    }
  }
  if (!stepped) return MUJOCO_ERROR;
  bool good = mujoco_read_state(self, q, v) && !mj_warned;
  std::copy(out, out + nv, applied);
  for (Py_ssize_t j = 0; j < self->n_motor; ++j) {  // what MuJoCo applied (MujocoPlant.advance)
    const std::int64_t i = motor_joint[j];
    applied[i] = qfrc_actuator[dof[i]];
    good = good && std::abs(applied[i] - out[i]) <= APPLIED_TOLERANCE * (std::abs(out[i]) + 1.0);
  }
  return good ? DONE : BAD_PERIOD;
}

// The Pinocchio plant's period k under τ (PinocchioPlant.advance): τ clipped at the limits
// into ``applied``, then `substeps` RK4 steps of h / substeps from (q, q̇) in place, the first
// taking the sample's disturbance ``d`` (nv, or null), each the time-only part of the run's
// block. DONE, or BAD_PERIOD at the first step whose state is bad (that state left in q, q̇).
int rk4_period(LoopObject* self, Py_ssize_t k, const double* tau, const double* d, double* q,
               double* v, double* applied, bool* saturated) {
  const Py_ssize_t nv = self->nv, ns = self->substeps;
  const double* limit = loop_buf<double>(self, L_LIMIT);
  bool hit = false;
  for (Py_ssize_t i = 0; limit != nullptr && i < nv; ++i) hit = hit || std::abs(tau[i]) > limit[i];
  for (Py_ssize_t i = 0; i < nv; ++i)  // np.clip(τ, −limit, limit) where some |τ_i| > limit_i
    applied[i] = !hit ? tau[i] : (tau[i] < -limit[i] ? -limit[i] : (tau[i] > limit[i] ? limit[i] : tau[i]));
  *saturated = hit;
  const double hs = self->dt / static_cast<double>(ns);
  const double* viscous = loop_buf<double>(self, L_VISCOUS);
  const double* time = self->block == nullptr ? nullptr
                       : self->block + (k - self->block_first) * ns * 3 * nv;
  for (Py_ssize_t s = 0; s < ns; ++s) {
    if (!rk4_step(self->rk4, q, v, applied, hs, s == 0 ? d : nullptr,
                  time == nullptr ? nullptr : time + s * 3 * nv, viscous, q, v))
      return BAD_PERIOD;
  }
  return DONE;
}

// The time-only disturbance at sample k (nv values), or null without one.
const double* loop_time_part(const LoopObject* self, Py_ssize_t k) {
  if (self->plant == RK4)
    return self->block == nullptr ? nullptr
           : self->block + (k - self->block_first) * self->substeps * 3 * self->nv;
  const double* d_sample = loop_buf<double>(self, L_D_SAMPLE);
  return d_sample == nullptr ? nullptr : d_sample + k * self->nv;
}

// p = M q̇ and β = Cᵀ q̇ − G at the Step's last sample, M from the upper triangle CRBA fills.
void loop_momentum(const LoopObject* self, const double* v, double* p, double* beta) {
  const Data& data = *self->step->data;
  const Py_ssize_t nv = self->nv;
  for (Py_ssize_t i = 0; i < nv; ++i) {
    double pi = 0.0, bi = 0.0;
    for (Py_ssize_t j = 0; j < nv; ++j) {
      pi += (i <= j ? data.M(i, j) : data.M(j, i)) * v[j];
      bi += data.C(j, i) * v[j];
    }
    p[i] = pi;
    beta[i] = bi - data.g[i];
  }
}

// The measurement of sample k into (q_m, q̇_m) (absmc/sensors.py SensorStream.measure): the
// recorded state of sample j = max(0, k − delay), its quantised coordinates rounded to their
// encoder steps (np.round: half to even), plus row j of the noise, q ⊕ noise by
// pin::integrate off a vector space. ``scratch``: nq values.
void loop_measure(const LoopObject* self, Py_ssize_t k, double* q_m, double* v_m,
                  double* scratch) {
  const Py_ssize_t nq = self->nq, nv = self->nv, j = k > self->delay ? k - self->delay : 0;
  const double *q = loop_buf<double>(self, L_REC_Q) + j * nq,
               *v = loop_buf<double>(self, L_REC_V) + j * nv;
  std::copy(q, q + nq, q_m);
  std::copy(v, v + nv, v_m);
  const std::int64_t* quantised = loop_buf<std::int64_t>(self, L_QUANTISED);
  const double* resolution = loop_buf<double>(self, L_RESOLUTION);
  for (Py_ssize_t i = 0; i < self->n_quantised; ++i) {
    double& x = q_m[quantised[i]];
    x = std::nearbyint(x / resolution[i]) * resolution[i];
  }
  if (const double* noise = loop_buf<double>(self, L_NOISE_Q)) {
    noise += j * nv;
    if (self->step->vector_space) {
      for (Py_ssize_t i = 0; i < nv; ++i) q_m[i] = q_m[i] + noise[i];
    } else {
      std::copy(q_m, q_m + nq, scratch);
      using Vec = Eigen::Map<const Eigen::VectorXd>;
      Eigen::Map<Eigen::VectorXd> out(q_m, nq);
      pin::integrate(*self->step->owner->model, Vec(scratch, nq), Vec(noise, nv), out);
    }
  }
  if (const double* noise = loop_buf<double>(self, L_NOISE_V))
    for (Py_ssize_t i = 0; i < nv; ++i) v_m[i] = v_m[i] + noise[j * nv + i];
}

// Sample k: the state recorded, the controller's Step at it or at its measurement (on the
// applied τ after a clipped period), its τ, d̂, D̂ and the momentum terms recorded, and the
// sample's disturbance (the kernels.add_forcing sum at τ = 0) into ``d`` and its record.
// DONE, or PYTHON_SAMPLE (the Step refused the sample: nothing of it committed), BAD_TORQUE
// or FAULTED (LoopStop). ``measured``: scratch of 2 nq + nv values.
int loop_sample(LoopObject* self, Py_ssize_t k, bool clipped, double* d, double* measured) {
  const Py_ssize_t nq = self->nq, nv = self->nv;
  const double *q = loop_buf<double>(self, L_PLANT_Q), *v = loop_buf<double>(self, L_PLANT_V);
  const double* tau = loop_buf<double>(self, L_TAU);
  double* cs = loop_buf<double>(self, L_CS);
  std::copy(q, q + nq, loop_buf<double>(self, L_REC_Q) + k * nq);
  std::copy(v, v + nv, loop_buf<double>(self, L_REC_V) + k * nv);
  const double *q_in = q, *v_in = v;
  if (self->sensed) {
    loop_measure(self, k, measured, measured + nq, measured + nq + nv);
    q_in = measured;
    v_in = measured + nq;
  }
  if (clipped) {  // the observer takes what was applied (docs/design.md §9)
    const double* applied = loop_buf<double>(self, L_PLANT_APPLIED);
    std::copy(applied, applied + nv, loop_buf<double>(self, L_APPLIED_IN));
    cs[self->cs_applied] = 1.0;
  }
  const std::int64_t status = step_compute(
      self->step, q_in, v_in, loop_buf<double>(self, L_Q_REF) + k * nq,
      loop_buf<double>(self, L_V_REF) + k * nv, loop_buf<double>(self, L_A_REF) + k * nv);
  if (status != 0) {
    cs[self->cs_applied] = 0.0;  // as refused(): the Python loop gives it again
    return PYTHON_SAMPLE;
  }
  double tt = 0.0;
  for (Py_ssize_t i = 0; i < nv; ++i) tt += tau[i] * tau[i];
  std::copy(tau, tau + nv, loop_buf<double>(self, L_REC_TAU) + k * nv);
  if (double* rec_d = loop_buf<double>(self, L_REC_D)) {
    const double *viscous = loop_buf<double>(self, L_VISCOUS), *dt = loop_time_part(self, k);
    for (Py_ssize_t i = 0; i < nv; ++i)
      rec_d[k * nv + i] = d[i] = 0.0 + (dt != nullptr ? dt[i] : 0.0) - viscous[i] * v[i];
  }
  if (const double* dh = loop_buf<double>(self, L_DHAT))
    std::copy(dh, dh + nv, loop_buf<double>(self, L_REC_DHAT) + k * nv);
  if (const double* dh = loop_buf<double>(self, L_DHAT2))
    std::copy(dh, dh + nv, loop_buf<double>(self, L_REC_DHAT2) + k * nv);
  if (double* p = loop_buf<double>(self, L_REC_P))
    loop_momentum(self, v, p + k * nv, loop_buf<double>(self, L_REC_BETA) + k * nv);
  if (!std::isfinite(tt)) return BAD_TORQUE;
  if (loop_buf<double>(self, L_SS)[self->ss_fault] != 0.0) return FAULTED;  // the run ends
  return DONE;
}

// run()'s optional block argument: the Pinocchio plant's time-only disturbance (periods
// ``first`` … first + n − 1, substeps, 3, nv) covering periods k0 … k1 − 1, or None. False
// with a Python error set when it does not fit.
bool loop_take_block(LoopObject* self, Buffer& block, PyObject* obj, PyObject* first_o,
                     Py_ssize_t k0, Py_ssize_t k1) {
  self->block = nullptr;
  if (obj == Py_None) return true;
  const Py_ssize_t first = PyLong_AsSsize_t(first_o), unit = self->substeps * 3 * self->nv;
  if (first == -1 && PyErr_Occurred()) return false;
  const Py_ssize_t n = k1 - first;
  if (self->plant != RK4 || first < 0 || first > k0 || !block.take(obj, n * unit) ||
      loop_buf<double>(self, L_VISCOUS) == nullptr) {
    // a longer block is refused by take(): Python passes it cut to the run
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop.run: the disturbance block does not "
                    "cover the periods (Pinocchio plant, with a disturbance, only)");
    return false;
  }
  self->block = block.doubles();
  self->block_first = first;
  self->block_n = n;
  return true;
}

// Loop.run(k0, k1, clipped[, block, first]) -> (k, stop, clipped, violations, saturated):
// samples and periods k0 … k1 − 1, from the plant's state buffers. ``stop`` (LoopStop) says
// where k is: DONE, k = k1; PYTHON_SAMPLE, sample k is for the Python loop (the Step refused
// it, nothing of it committed); FAULTED, sample k recorded and the safety layer faulted;
// BAD_PERIOD, period k ran (or its RK4 step went bad) but its end state is bad, or MuJoCo
// warned in it, or an actuator's torque (read back) is not the one sent (the state in the
// plant's buffers); MUJOCO_ERROR, MuJoCo stopped in period k (Loop.error says why);
// BAD_TORQUE, the Step committed a non-finite τ at sample k. ``clipped``: whether the last
// period clipped τ and the observer takes the applied τ; ``violations``: clipped periods
// among those run; ``saturated``: whether the last one clipped. ``block`` and ``first``: the
// Pinocchio plant's time-only disturbance (loop_take_block), when it has one.
PyObject* loop_run(LoopObject* self, PyObject* const* args, Py_ssize_t nargs) {
  if (self->step == nullptr) {
    PyErr_SetString(PyExc_ValueError, "absmc._native.Loop was not initialised");
    return nullptr;
  }
  if (nargs != 3 && nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "run(k0, k1, clipped[, block, first]) takes 3 or 5 "
                    "arguments");
    return nullptr;
  }
  const Py_ssize_t k0 = PyLong_AsSsize_t(args[0]), k1 = PyLong_AsSsize_t(args[1]);
  const int clipped_in = PyObject_IsTrue(args[2]);
  if (PyErr_Occurred() || clipped_in < 0) return nullptr;
  if (k0 < 0 || k1 < k0 || k1 > self->rows - 1) {
    PyErr_Format(PyExc_ValueError, "absmc._native.Loop.run: periods %zd to %zd of %zd",
                 k0, k1, self->rows - 1);
    return nullptr;
  }
  Buffer block;
  if (!loop_take_block(self, block, nargs == 5 ? args[3] : Py_None,
                       nargs == 5 ? args[4] : Py_None, k0, k1))
    return nullptr;
  double *q = loop_buf<double>(self, L_PLANT_Q), *v = loop_buf<double>(self, L_PLANT_V),
         *applied = loop_buf<double>(self, L_PLANT_APPLIED);
  const double* tau = loop_buf<double>(self, L_TAU);
  std::vector<double> d(self->nv), scratch(2 * self->nv), measured(2 * self->nq + self->nv);
  const bool disturbed = loop_buf<double>(self, L_VISCOUS) != nullptr;
  bool clipped = clipped_in != 0, saturated = false;
  Py_ssize_t violations = 0, k = k0;
  int stop = DONE;
  for (; k < k1; ++k) {
    stop = loop_sample(self, k, clipped, d.data(), measured.data());
    if (stop != DONE) break;
    stop = self->plant == RK4
               ? rk4_period(self, k, tau, disturbed ? d.data() : nullptr, q, v, applied,
                            &saturated)
               : mujoco_period(self, k, tau, q, v, applied, &saturated, scratch.data(),
                               scratch.data() + self->nv);
    if (stop != DONE) break;
    if (self->limited) {
      std::copy(applied, applied + self->nv, loop_buf<double>(self, L_REC_APPLIED) + k * self->nv);
      violations += saturated;
      clipped = self->feed_applied && saturated;
    }
  }
  self->block = nullptr;
  return Py_BuildValue("niNnN", k, stop, PyBool_FromLong(clipped), violations,
                       PyBool_FromLong(saturated));
}

PyObject* loop_error(LoopObject*, void*) { return PyUnicode_FromString(mj_error_text); }

PyMethodDef loop_methods[] = {
    {"run", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)(void)>(loop_run)),
     METH_FASTCALL,
     "run(k0, k1, clipped[, block, first]) -> (k, stop, clipped, violations, saturated): "
     "simulate's periods k0 … k1 − 1 on the plant."},
    {nullptr, nullptr, 0, nullptr}};

PyGetSetDef loop_getset[] = {
    {"error", reinterpret_cast<getter>(loop_error), nullptr,
     "The last MuJoCo error's text (this thread).", nullptr},
    {nullptr, nullptr, nullptr, nullptr, nullptr}};

PyTypeObject LoopType = {PyVarObject_HEAD_INIT(nullptr, 0)};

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
                  "One control period: Pinocchio's passes and the step's stages.", step_init,
                  step_dealloc, step_methods) ||
      !ready_type(PlantType, "absmc._native.Plant",
                  "The simulator's RK4 step with Pinocchio's ABA.", plant_init,
                  plant_dealloc, plant_methods) ||
      !ready_type(LoopType, "absmc._native.Loop",
                  "simulate()'s periods on a plant, compiled.", loop_init, loop_dealloc,
                  loop_methods, loop_getset))
    return nullptr;
  PyObject* mod = PyModule_Create(&moduledef);
  if (mod == nullptr) return nullptr;
  const std::pair<const char*, PyTypeObject*> types[] = {
      {"Model", &ModelType}, {"Step", &StepType}, {"Plant", &PlantType},
      {"Loop", &LoopType}};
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
