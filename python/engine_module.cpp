// plies._engine: the engine, the vote and the dataset store for Python.
// A thin adapter: every computation is the C++ library's (infer/, src/);
// this file only converts between NumPy and the C++ types, and maps
// plies::Error / UsageError to plies.Error (a RuntimeError) / plies.UsageError
// (a ValueError) carrying the same one-line message.
//
// No LibTorch here, so `import plies` loads in milliseconds; cv and train
// live in plies._train (train_module.cpp), loaded on first use.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "infer/engine.hpp"
#include "infer/plies_infer.h"
#include "infer/vote.hpp"
#include "src/dataset.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "python/keyword_spelling.hpp"

namespace py = pybind11;
using namespace pybind11::literals;

namespace plies::python {
namespace {

// A float32 C-contiguous array as given (no copy), or a converted copy of
// anything NumPy can turn into one (lists, float64, strided views).
using FloatArray = py::array_t<float, py::array::c_style>;
// NumPy would also parse strings ("100" -> 100.0) and take None as a 0-D
// object array; only booleans, integers and floats are numbers here. A list
// is parsed into an array once, then that array is cast.
bool is_number_kind(const py::array& a) {
  const char k = a.dtype().kind();
  return k == 'b' || k == 'i' || k == 'u' || k == 'f';
}
FloatArray as_float_array(py::handle h, const char* what) {
  if (FloatArray::check_(h)) return py::reinterpret_borrow<FloatArray>(h);
  const py::array src = py::array::ensure(h);
  if (!src || !is_number_kind(src)) throw py::type_error(std::string(what) + ": expected an array of numbers");
  auto a = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(src);
  if (!a) throw py::type_error(std::string(what) + ": expected an array of numbers");
  return a;
}
// A reading or a probability vector: 1-D (a [1, n] row would hide a caller's
// mix-up of one reading with a batch).
void require_1d(const py::array& a, const char* what, const char* name) {
  if (a.ndim() != 1)
    throw UsageError(std::string(what) + ": " + name + " must be 1-D, got " + std::to_string(a.ndim()) + "-D");
}

// Arguments taken as they come and checked in the call (as_float_array):
// pybind11's own array_t caster costs about 0.3 us per argument, as much as a
// small model's whole push (bench/python_push.py). Their casters below only
// name them for help().
struct ReadingArg {
  py::handle h;
};
struct OutArg {
  py::handle h;
};

}  // namespace
}  // namespace plies::python

namespace pybind11::detail {
template <>
struct type_caster<plies::python::ReadingArg> {
  PYBIND11_TYPE_CASTER(plies::python::ReadingArg, const_name("numpy.ndarray[numpy.float32]"));
  bool load(handle src, bool) {
    value.h = src;
    return true;
  }
};
template <>
struct type_caster<plies::python::OutArg> {
  PYBIND11_TYPE_CASTER(plies::python::OutArg, const_name("numpy.ndarray[numpy.float32]"));
  bool load(handle src, bool) {
    value.h = src;
    return true;
  }
};
}  // namespace pybind11::detail

namespace plies::python {
namespace {

// The engine and the one Prediction it writes into, so that push allocates
// nothing on the C++ side (Python's result tuple and array are the only
// allocations; push_into avoids those too).
struct PyEngine {
  Engine eng;
  Prediction p;
  std::string path, precision;
  // Set while predict runs without the GIL: another Python thread must not
  // push into (or reset) the same engine meanwhile. Read and written with the
  // GIL held only, so a plain bool is enough.
  bool busy = false;

  PyEngine(Engine e, std::string path_, std::string prec) : eng(std::move(e)), path(std::move(path_)), precision(std::move(prec)) {}

  void check_idle() const {
    if (busy) throw UsageError("plies.Engine: " + path + " is in use by predict() in another thread");
  }
  // Clears `busy` however the GIL-free section ends.
  struct Busy {
    PyEngine& e;
    explicit Busy(PyEngine& e_) : e(e_) {
      e.check_idle();
      e.busy = true;
    }
    ~Busy() { e.busy = false; }
  };

  // The reading's values, or UsageError naming the width mismatch (the C++
  // checked push refuses it silently: a controller cannot throw at 400 Hz).
  const float* reading(const FloatArray& a, const char* what) const {
    check_idle();
    require_1d(a, what, "reading");
    if (std::size_t(a.size()) != eng.channels())
      throw UsageError(std::string(what) + ": a reading of " + std::to_string(a.size()) + " values, the model " + path +
                       " expects " + std::to_string(eng.channels()) + " channels");
    return a.data();
  }
  // One push; the label (-1 if invalid) and the probabilities in `out` [K]
  // (NaN if invalid, as predict_window writes them).
  int push(const float* r, float* out) noexcept {
    const std::size_t K = eng.classes();
    if (eng.push(r, p)) {
      std::memcpy(out, p.proba.data(), K * sizeof(float));
      return p.label;
    }
    for (std::size_t k = 0; k < K; ++k) out[k] = std::numeric_limits<float>::quiet_NaN();
    return -1;
  }
};

EpisodeRule rule_of(const std::string& name) {
  EpisodeRule r;
  if (!parse_episode_rule(name, r))
    throw UsageError("rule: '" + name + "' is not one of " + std::string(kEpisodeRuleNames));
  return r;
}

// NumPy views of a Dataset's vectors: no copy, the Dataset object stays alive
// as the array's base.
// Read-only: they show the Dataset as loaded (or as built), which the
// trainers read without the GIL.
template <class T>
py::array readonly_view(py::object owner, const T* data, std::vector<py::ssize_t> shape) {
  py::array a = py::array_t<T>(shape, data, owner);
  a.attr("setflags")("write"_a = false);
  return a;
}
// Episode e of d, Python's way: -1 is the last; IndexError past either end.
std::size_t episode_index(const Dataset& d, py::ssize_t e) {
  const auto E = py::ssize_t(d.num_episodes());
  if (e < 0) e += E;
  if (e < 0 || e >= E) throw py::index_error("episode " + std::to_string(e) + " of " + std::to_string(E));
  return std::size_t(e);
}
template <class T>
py::object view(py::object owner, const std::vector<T>& v, std::vector<py::ssize_t> shape) {
  if (v.empty()) return py::none();
  return readonly_view(owner, v.data(), shape);
}

std::string shape_text(const py::array& a) {
  std::string s = "shape (";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

template <class T>
std::vector<T> to_vector(py::handle h, const char* what) {
  // Labels, offsets and groups are integers: a cast would truncate 1.7 to 1.
  const py::array src = py::array::ensure(h);
  const char kind = src ? src.dtype().kind() : 'O';
  const bool ok = std::is_integral_v<T> ? (kind == 'i' || kind == 'u' || (kind == 'f' && src.size() == 0))
                                        : (kind == 'b' || kind == 'i' || kind == 'u' || kind == 'f');
  if (!ok)
    throw UsageError(std::string(what) + (std::is_integral_v<T> ? ": expected integers" : ": expected numbers") +
                     ", got an array of dtype " + std::string(py::str(src ? py::object(src.dtype()) : py::str("?"))));
  // ... and a cast would wrap 2**32 + 1 to 1: values past T's range are named, not wrapped.
  if constexpr (std::is_integral_v<T>)
    if (src.size() > 0)
      for (const bool low : {true, false}) {
        // .item(): a Python int, compared exactly (NumPy 1.x compares uint64 with an int in float64).
        const py::object v = src.attr(low ? "min" : "max")().attr("item")();
        const py::int_ bound(low ? std::numeric_limits<T>::min() : std::numeric_limits<T>::max());
        const int past = PyObject_RichCompareBool(v.ptr(), bound.ptr(), low ? Py_LT : Py_GT);
        if (past < 0) throw py::error_already_set();
        if (past == 1)
          throw UsageError(std::string(what) + ": " + std::string(py::str(v)) + " does not fit a " +
                           std::to_string(8 * sizeof(T)) + "-bit integer");
      }
  auto a = py::array_t<T, py::array::c_style | py::array::forcecast>::ensure(src);
  if (!a) throw py::type_error(std::string(what) + ": expected an array of numbers");
  if (a.ndim() != 1) throw UsageError(std::string(what) + ": expected a 1-D array, got " + std::to_string(a.ndim()) + "-D");
  return std::vector<T>(a.data(), a.data() + a.size());
}

// The cast to float32 turns a float64 value past 3.4e38 into Inf, which the
// dataset check would then call "not finite": name it as what it was.
void name_values_past_float32(py::handle given, const std::vector<float>& cast, const std::vector<std::string>& channels) {
  std::size_t i = 0;
  while (i < cast.size() && std::isfinite(cast[i])) ++i;
  if (i == cast.size()) return;
  const auto wide = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(given);
  if (!wide || std::size_t(wide.size()) != cast.size() || !std::isfinite(wide.data()[i])) return;  // a real NaN/Inf
  const std::size_t C = channels.size();
  throw UsageError("readings: row " + std::to_string(i / C) + " channel " + channels[i % C] + ": " +
                   std::string(py::str(py::float_(wide.data()[i]))) +
                   " is too large for a 32-bit float reading (at most 3.4e38 in magnitude)");
}

Dataset make_dataset(py::object readings, py::object episode_offsets, py::object labels,
                     std::vector<std::string> classes, std::vector<std::string> channels, double rate_hz,
                     py::object timestamps, py::object reading_labels, py::object groups, py::dict episode_meta,
                     std::string source) {
  Dataset ds;
  ds.classes = std::move(classes);
  ds.channels = std::move(channels);
  ds.rate_hz = rate_hz;
  ds.source = std::move(source);
  const FloatArray r = as_float_array(readings, "readings");
  if (r.ndim() != 2 || std::size_t(r.shape(1)) != ds.channels.size())
    throw UsageError("readings: expected an array [N, " + std::to_string(ds.channels.size()) +
                     "] (one column per channel name), got " + shape_text(r));
  ds.readings.assign(r.data(), r.data() + r.size());
  if (!FloatArray::check_(readings)) name_values_past_float32(readings, ds.readings, ds.channels);
  ds.episode_offsets = to_vector<int64_t>(episode_offsets, "episode_offsets");
  ds.labels = to_vector<int32_t>(labels, "labels");
  if (!timestamps.is_none()) ds.timestamps = to_vector<double>(timestamps, "timestamps");
  if (!reading_labels.is_none()) ds.reading_labels = to_vector<int32_t>(reading_labels, "reading_labels");
  if (!groups.is_none()) ds.groups = to_vector<int64_t>(groups, "groups");
  for (auto [key, value] : episode_meta) {
    MetaColumn col;
    col.name = py::str(key);
    const std::string what = "episode_meta['" + col.name + "']";
    if (py::isinstance<py::str>(value) || !py::hasattr(value, "__iter__"))
      throw UsageError(what + ": expected a list or array with one entry per episode");
    // Text if any entry is a string, numbers otherwise (the two column kinds of the file).
    bool text = false;
    py::object entries = py::reinterpret_borrow<py::object>(value);
    if (py::isinstance<py::array>(value)) {
      // NumPy text (dtype <U, or objects holding str): its entries as Python strings.
      const char kind = py::array(entries).dtype().kind();
      if (kind == 'U' || kind == 'O') entries = entries.attr("tolist")();
    }
    if (!py::isinstance<py::array>(entries))
      for (auto v : entries) text |= py::isinstance<py::str>(v);
    if (text) {
      std::size_t i = 0;
      for (auto v : entries) {
        if (!py::isinstance<py::str>(v))
          throw UsageError(what + ": entry " + std::to_string(i) + " is " + std::string(py::str(py::repr(v))) +
                           ", but the column holds text: every entry must be a string");
        col.texts.push_back(v.cast<std::string>());
        ++i;
      }
    } else {
      col.is_numeric = true;
      col.numbers = to_vector<double>(entries, what.c_str());
    }
    ds.episode_meta.push_back(std::move(col));
  }
  ds.validate("plies.Dataset");
  return ds;
}

}  // namespace
}  // namespace plies::python

PYBIND11_MODULE(_engine, m) {
  using namespace plies;
  using namespace plies::python;
  m.doc() = "plies' engine, episode vote and dataset store (the C++ library, no LibTorch). Use the package `plies`.";
  m.attr("__version__") = plies_version();  // the library's (infer/plies_infer.h), as plies --version says

  // plies::Error -> plies.Error (RuntimeError), UsageError -> plies.UsageError (ValueError): the same one-line message.
  static py::exception<Error> error(m, "Error", PyExc_RuntimeError);
  static py::exception<UsageError> usage_error(m, "UsageError", PyExc_ValueError);
  error.doc() = "A runtime failure (a bad file, bad data), carrying plies' one-line message naming the file.";
  usage_error.doc() = "A request that cannot be (a bad option, a wrong width), carrying plies' one-line message.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      error(keyword_spelling(e.what()).c_str());
    } catch (const UsageError& e) {
      usage_error(keyword_spelling(e.what()).c_str());
    }
  });

  // ---- Engine ---------------------------------------------------------------
  py::class_<PyEngine>(m, "Engine", R"doc(
The real-time engine: one reading in, one prediction out (infer/engine.hpp).

    eng = plies.Engine("gru.plies")          # loads and allocates everything
    eng.reset()                              # at grasp onset (the gripper closes)
    label, proba = eng.push(reading)         # reading: [channels] raw values
    labels, proba = eng.predict(readings)    # a whole episode [N, channels] from reset

Any native model file (`plies train ... -o model.plies`): deep (mlp, cnn,
lstm, gru, bilstm, cnn-lstm, cnn-gru) or classical (knn, svm, logreg, forest).
Outputs are the C++ engine's, bit for bit. Causal models stream: push gives
exactly what the windowed model gives; recurrent state is carried from
reset(). bilstm runs over the trailing `streaming_window` readings.

A reading with NaN or Inf, or a value beyond a million standard deviations
of the training data (a garbled frame), gives label -1 and NaN probabilities
and leaves the state untouched; a reading of the wrong width raises plies.UsageError
(a ValueError). One Engine serves one thread at a time: while predict() runs
(it releases the GIL), push, reset or predict on the same engine from another
thread raise plies.UsageError; make one Engine per thread.
)doc")
      .def(py::init([](const std::filesystem::path& file, const std::string& precision, bool classical_proba) {
             const std::string path = file.string();
             EngineOptions o;
             if (!stream::parse_precision(precision.c_str(), o.precision))
               throw UsageError("precision: '" + precision + "' is not one of fp32, bf16, int8");
             o.classical_proba = classical_proba;
             Engine eng = Engine::open(path, o);  // refuses bf16 and int8 for a classical model
             const char* applied = stream::precision_name(eng.model().precision);
             return std::make_unique<PyEngine>(std::move(eng), path, applied);
           }),
           "path"_a, "precision"_a = "fp32", "classical_proba"_a = true, R"doc(
Opens a native model file.

path: the model file (plies train -o FILE).
precision: deep models' weights, "fp32" (exact), "bf16" or "int8" (int8 also quantises each
    layer's inputs, W8A8: docs/engine.md); classical models run exactly ("fp32" only).
classical_proba: classical models also compute predict_proba (for kNN a second search);
    False gives the label alone with one-hot probabilities, at half the kNN latency.
Raises plies.Error naming the file if it is missing, truncated or not a model.
)doc")
      .def("reset",
           [](PyEngine& e) {
             e.check_idle();
             e.eng.reset();
           },
           "Clears the streaming state (ring buffers, recurrent state). Call it at grasp onset.")
      .def(
          "push",
          [](PyEngine& e, ReadingArg reading) {
            const FloatArray a = as_float_array(reading.h, "plies.Engine.push");
            const float* r = e.reading(a, "plies.Engine.push");
            py::array_t<float> proba(py::ssize_t(e.eng.classes()));
            const int label = e.push(r, proba.mutable_data());
            return py::make_tuple(label, std::move(proba));
          },
          "reading"_a, R"doc(
Consumes one reading and returns (label, proba).

reading: [channels] raw (unstandardised) values; float32 C-contiguous is used
    as is, anything else (a list, float64) is converted first.
Returns (label, proba): the predicted class (int) and a new float32 array
    [classes] of probabilities; (-1, NaNs) for a reading with NaN or Inf or a
    value beyond a million training standard deviations.
Raises plies.UsageError if the reading's width is not `channels`.
See push_into for a form that allocates nothing.
)doc")
      .def(
          "push_into",
          [](PyEngine& e, ReadingArg reading, OutArg out_) {
            const FloatArray a = as_float_array(reading.h, "plies.Engine.push_into");
            const float* r = e.reading(a, "plies.Engine.push_into");
            // `out` is never converted: a converted copy would take the result and be thrown away.
            if (!FloatArray::check_(out_.h))
              throw py::type_error("plies.Engine.push_into: out must be a float32 C-contiguous numpy array");
            auto out = py::reinterpret_borrow<FloatArray>(out_.h);
            require_1d(out, "plies.Engine.push_into", "out");
            if (!out.writeable()) throw UsageError("plies.Engine.push_into: out is read-only");
            if (std::size_t(out.size()) != e.eng.classes())
              throw UsageError("plies.Engine.push_into: out holds " + std::to_string(out.size()) +
                               " values, the model " + e.path + " has " + std::to_string(e.eng.classes()) + " classes");
            return e.push(r, out.mutable_data());
          },
          "reading"_a, "out"_a, R"doc(
Like push, but writes the probabilities into `out` and returns the label.

out: a writable float32 C-contiguous array of `classes` values, e.g.
    out = numpy.empty(eng.classes, numpy.float32), reused for every reading.
Nothing is allocated per call.
)doc")
      .def(
          "predict",
          [](PyEngine& e, ReadingArg readings, bool reset) {
            const FloatArray a = as_float_array(readings.h, "plies.Engine.predict");
            const std::size_t C = e.eng.channels(), K = e.eng.classes();
            if (a.ndim() != 2 || std::size_t(a.shape(1)) != C)
              throw UsageError("plies.Engine.predict: expected readings [N, " + std::to_string(C) + "], got " +
                               std::to_string(a.ndim()) + "-D with " +
                               std::to_string(a.ndim() ? a.shape(a.ndim() - 1) : 0) + " columns; the model " +
                               e.path + " expects " + std::to_string(C) + " channels");
            const std::size_t N = std::size_t(a.shape(0));
            py::array_t<int32_t> labels{py::ssize_t(N)};
            py::array_t<float> proba({py::ssize_t(N), py::ssize_t(K)});
            const float* x = a.data();
            int32_t* l = labels.mutable_data();
            float* q = proba.mutable_data();
            {
              PyEngine::Busy busy(e);
              py::gil_scoped_release nogil;  // pure C++ over buffers this call holds
              if (reset) e.eng.reset();
              for (std::size_t t = 0; t < N; ++t) l[t] = e.push(x + t * C, q + t * K);
            }
            return py::make_tuple(std::move(labels), std::move(proba));
          },
          "readings"_a, "reset"_a = true, R"doc(
Streams a whole sequence: reset() (unless reset=False), then push every row.

readings: [N, channels]; float32 C-contiguous is read in place (no copy),
    anything else is converted first.
Returns (labels, proba): int32 [N] and float32 [N, classes], row t being what
    push gave for reading t (label -1 and NaNs for a reading push refuses).
The engine keeps the state after the last row. Releases the GIL while it runs.
)doc")
      .def_property_readonly("channels", [](const PyEngine& e) { return e.eng.channels(); },
                             "Values per reading (C).")
      .def_property_readonly("classes", [](const PyEngine& e) { return e.eng.classes(); }, "Number of classes (K).")
      .def_property_readonly("class_names", [](const PyEngine& e) { return e.eng.class_names(); },
                             "Class names, index = label, e.g. ['0 layers', ..., '3 layers'].")
      .def_property_readonly("channel_names", [](const PyEngine& e) { return e.eng.model().channels; },
                             "Channel names the model was trained on, e.g. ['m0_x', ..., 'm4_z'].")
      .def_property_readonly("kind", [](const PyEngine& e) { return e.eng.kind(); },
                             "Model family: 'knn', 'svm', 'logreg', 'forest', 'mlp', 'cnn', 'lstm', 'gru', 'bilstm', "
                             "'cnn-lstm' or 'cnn-gru'.")
      .def_property_readonly("deep", [](const PyEngine& e) { return e.eng.model().deep; }, "True for a deep model.")
      .def_property_readonly("path", [](const PyEngine& e) { return e.path; }, "The model file.")
      .def_property_readonly("precision", [](const PyEngine& e) { return e.precision; },
                             "Weight precision as applied: 'fp32', 'bf16' or 'int8' for a deep model; 'fp32' for a "
                             "classical one (always exact, whatever was asked).")
      .def_property_readonly("streaming_window", [](const PyEngine& e) { return e.eng.streaming_window(); },
                             "bilstm: the trailing window each push runs over; 0 for O(1) streaming models.")
      .def("__repr__", [](const PyEngine& e) {
        return "<plies.Engine " + e.eng.kind() + " '" + e.path + "': " + std::to_string(e.eng.channels()) +
               " channels, " + std::to_string(e.eng.classes()) + " classes>";
      });

  // The C++ side of bench/python_push.py: the same pushes timed in a C++ loop,
  // so the Python call's overhead is the difference measured in one run.
  m.def(
      "_time_push",
      [](PyEngine& e, ReadingArg readings) {
        const FloatArray a = as_float_array(readings.h, "plies._engine._time_push");
        const std::size_t C = e.eng.channels();
        if (a.ndim() != 2 || std::size_t(a.shape(1)) != C) throw UsageError("_time_push: expected readings [N, C]");
        const std::size_t N = std::size_t(a.shape(0));
        py::array_t<int64_t> ns{py::ssize_t(N)};
        int64_t* t = ns.mutable_data();
        const float* x = a.data();
        volatile int sink = 0;  // keeps the pushes observable
        PyEngine::Busy busy(e);
        py::gil_scoped_release nogil;
        for (std::size_t i = 0; i < N; ++i) {
          const auto t0 = std::chrono::steady_clock::now();
          e.eng.push(x + i * C, e.p);
          const auto t1 = std::chrono::steady_clock::now();
          sink = sink + e.p.label;
          t[i] = std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
        }
        return ns;
      },
      "engine"_a, "readings"_a,
      "Benchmark helper: pushes each row of readings [N, C] in a C++ loop; returns int64 [N], ns per push "
      "(each timed with steady_clock).");

  // ---- Vote -------------------------------------------------------------------
  py::class_<Vote>(m, "Vote", R"doc(
The episode decision over the last M predictions (infer/vote.hpp), the same
class cross-validation scores episodes with.

    vote = plies.Vote(160, eng.classes)
    vote.reset()                       # with eng.reset(), at grasp onset
    vote.add(*eng.push(reading))       # invalid predictions (label -1) are skipped
    k = vote.decide("mode")            # -1 while empty

Rules: 'mode' (most frequent label, ties to the smallest class: the
reference policy), 'log-proba' (highest mean log-probability, floored at
1e-4; plies' default), 'mean-proba', 'last'.
)doc")
      .def(py::init([](long long M, long long K) {
             if (M < 1 || std::size_t(M) > kMaxVoteWindow || K < 1 || std::size_t(K) > kMaxClasses)
               throw UsageError("plies.Vote: M must be 1.." + std::to_string(kMaxVoteWindow) + " and K 1.." +
                                std::to_string(kMaxClasses) + ", not " + std::to_string(M) + " and " +
                                std::to_string(K));
             return Vote(std::size_t(M), std::size_t(K));
           }),
           "M"_a, "K"_a, "M: predictions voted over (1..2^24); K: classes (1..32).")
      .def("reset", &Vote::reset, "Forgets every prediction.")
      .def(
          "add",
          [](Vote& v, py::handle label, ReadingArg proba_) {
            // An int or a NumPy integer; True would count as class 1.
            if (PyBool_Check(label.ptr()) || !PyIndex_Check(label.ptr()))
              throw py::type_error("plies.Vote.add: label must be an integer class id (-1: none), not " +
                                   std::string(py::str(py::type::handle_of(label).attr("__name__"))));
            const py::object index = py::reinterpret_steal<py::object>(PyNumber_Index(label.ptr()));
            if (!index) throw py::error_already_set();
            int overflow = 0;
            const long long l = PyLong_AsLongLongAndOverflow(index.ptr(), &overflow);
            // Vote::add skips a label outside 0..K-1; only the int range is ours to keep.
            const bool fits = !overflow && l >= std::numeric_limits<int>::min() && l <= std::numeric_limits<int>::max();
            const int cls = fits ? int(l) : -1;
            const FloatArray proba = as_float_array(proba_.h, "plies.Vote.add");
            require_1d(proba, "plies.Vote.add", "proba");
            if (std::size_t(proba.size()) != v.classes())
              throw UsageError("plies.Vote.add: proba holds " + std::to_string(proba.size()) + " values, the vote has " +
                               std::to_string(v.classes()) + " classes");
            return v.add(cls, proba.data());
          },
          "label"_a, "proba"_a, "Adds one prediction; returns whether it counted (skipped: label -1 or out of range, or a "
          "probability that is negative, NaN or Inf).")
      .def(
          "decide", [](const Vote& v, const std::string& rule) { return v.decide(rule_of(rule)); },
          "rule"_a = episode_rule_name(kDefaultEpisodeRule),
          "The episode decision under `rule` ('mode', 'log-proba', 'mean-proba', 'last'); -1 while empty.")
      .def(
          "mean_proba",
          [](const Vote& v) {
            py::array_t<float> out(py::ssize_t(v.classes()));
            v.mean_proba(out.mutable_data());
            return out;
          },
          "Mean probability per class over the votes held (zeros if empty).")
      .def(
          "mean_log_proba",
          [](const Vote& v) {
            py::array_t<float> out(py::ssize_t(v.classes()));
            v.mean_log_proba(out.mutable_data());
            return out;
          },
          "Mean of log(max(p, 1e-4)) per class over the votes held (zeros if empty).")
      .def("count", &Vote::count, "label"_a, "Votes held for `label`.")
      .def("__repr__", [](const Vote& v) {
        return "<plies.Vote " + std::to_string(v.size()) + " of the last " + std::to_string(v.capacity()) +
               " predictions, " + std::to_string(v.classes()) + " classes>";
      })
      .def_property_readonly("size", &Vote::size, "Predictions held (at most capacity).")
      .def_property_readonly("capacity", &Vote::capacity, "M.")
      .def_property_readonly("classes", &Vote::classes, "K.")
      .def("__len__", &Vote::size);
  m.attr("episode_rules") = py::make_tuple("mode", "log-proba", "mean-proba", "last");
  m.attr("default_episode_rule") = episode_rule_name(kDefaultEpisodeRule);

  // ---- Dataset ------------------------------------------------------------
  py::class_<Dataset>(m, "Dataset", R"doc(
A plies dataset in memory (docs/dataset-format.md): every reading of every
episode, episodes concatenated.

    ds = plies.read_dataset("data.h5")
    ds.readings            # float32 [N, C], a view (no copy) of the loaded data
    ds.episode_offsets     # int64 [E+1]: episode e is rows offsets[e]:offsets[e+1]
    ds.labels              # int32 [E]
    ds.classes, ds.channels, ds.rate_hz
    ds.episode(e)          # float32 view of episode e's rows
    plies.write_dataset("copy.h5", ds)

Optional arrays (None when absent): timestamps float64 [N], reading_labels
int32 [N] (-1 = unlabelled: approach, release), groups int64 [E] (CV groups);
episode_meta: {name: numbers (a float64 array) or text (a list or NumPy array of str)} with E entries each.
The arrays are read-only views owned by this object.
)doc")
      .def(py::init(&make_dataset), "readings"_a, "episode_offsets"_a, "labels"_a, "classes"_a, "channels"_a,
           "rate_hz"_a, "timestamps"_a = py::none(), "reading_labels"_a = py::none(), "groups"_a = py::none(),
           "episode_meta"_a = py::dict(), "source"_a = "", R"doc(
Builds a dataset from arrays (copied) and checks it as plies does (shapes,
offsets, label range, finite readings): plies.Error names what is wrong.

readings: [N, C]; episode_offsets: [E+1] starting at 0; labels: [E] in 0..K-1;
classes: K names; channels: C names; rate_hz: nominal sampling rate.
)doc")
      .def_property_readonly("readings",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               return readonly_view(self, d.readings.data(),
                                                    {py::ssize_t(d.num_readings()), py::ssize_t(d.num_channels())});
                             },
                             "float32 [N, C], every reading (a read-only view).")
      .def_property_readonly("episode_offsets",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               return view(self, d.episode_offsets, {py::ssize_t(d.episode_offsets.size())});
                             },
                             "int64 [E+1].")
      .def_property_readonly("labels",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               if (d.labels.empty()) return py::object(py::array_t<int32_t>(0));
                               return view(self, d.labels, {py::ssize_t(d.labels.size())});
                             },
                             "int32 [E], the class of each episode.")
      .def_property_readonly("timestamps",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               return view(self, d.timestamps, {py::ssize_t(d.timestamps.size())});
                             },
                             "float64 [N] seconds since each episode's start, or None.")
      .def_property_readonly("reading_labels",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               return view(self, d.reading_labels, {py::ssize_t(d.reading_labels.size())});
                             },
                             "int32 [N] per-reading class (-1 unlabelled), or None.")
      .def_property_readonly("groups",
                             [](py::object self) {
                               const auto& d = self.cast<const Dataset&>();
                               return view(self, d.groups, {py::ssize_t(d.groups.size())});
                             },
                             "int64 [E] CV group of each episode, or None.")
      .def_property_readonly("episode_meta",
                             [](const Dataset& d) {
                               py::dict out;
                               for (const auto& c : d.episode_meta) {
                                 if (c.is_numeric) out[py::str(c.name)] = py::array_t<double>(py::ssize_t(c.numbers.size()), c.numbers.data());
                                 else out[py::str(c.name)] = py::cast(c.texts);
                               }
                               return out;
                             },
                             "{name: float64 array [E] or list of E str}: per-episode metadata (a copy).")
      .def_readonly("classes", &Dataset::classes, "Class names [K], index = class id.")
      .def_readonly("channels", &Dataset::channels, "Channel names [C].")
      .def_readonly("rate_hz", &Dataset::rate_hz, "Nominal sampling rate (Hz).")
      .def_readonly("source", &Dataset::source, "Provenance, e.g. 'simulated: plies simulate --seed 1'.")
      .def_property_readonly("num_readings", &Dataset::num_readings, "N.")
      .def_property_readonly("num_episodes", &Dataset::num_episodes, "E.")
      .def_property_readonly("num_channels", &Dataset::num_channels, "C.")
      .def_property_readonly("num_classes", &Dataset::num_classes, "K.")
      .def_property_readonly("simulated", &Dataset::is_simulated, "True if the source says 'simulated'.")
      .def(
          "episode",
          [](py::object self, py::ssize_t i) {
            const auto& d = self.cast<const Dataset&>();
            const std::size_t e = episode_index(d, i);
            return readonly_view(self, d.reading(std::size_t(d.episode_offsets[e])),
                                 {py::ssize_t(d.episode_length(e)), py::ssize_t(d.num_channels())});
          },
          "e"_a, "float32 [n, C]: the rows of episode e (a read-only view).")
      .def(
          "grasp",
          [](py::object self, py::ssize_t i) {
            const auto& d = self.cast<const Dataset&>();
            const std::size_t e = episode_index(d, i);
            const auto [begin, end] = d.labelled_range(e);  // what datasets/sequences.hpp cuts and streams
            return readonly_view(self, d.reading(begin),
                                 {py::ssize_t(end - begin), py::ssize_t(d.num_channels())});
          },
          "e"_a, R"doc(
float32 [n, C]: episode e from its grasp onset (its first labelled reading)
to its last labelled reading, a read-only view; empty if none is labelled.
What plies evaluate and predict stream a deep model over, after a reset:
push these, not the whole episode, to decide a grasp as they do.
)doc")
      .def(
          "grasp_labels",
          [](const Dataset& d, py::ssize_t i) {
            const std::size_t e = episode_index(d, i);
            const auto [begin, end] = d.labelled_range(e);
            py::array_t<int32_t> out(py::ssize_t(end - begin));
            for (std::size_t r = begin; r < end; ++r) out.mutable_at(py::ssize_t(r - begin)) = d.reading_label(r, e);
            return out;
          },
          "e"_a, R"doc(
int32 [n]: the label of each reading of grasp(e), a new array: the
episode's class, or -1 for a reading inside the grasp that reading_labels
marks unlabelled. plies evaluate pushes such a reading (the model's state
goes on) but leaves it out of the vote: add to a Vote only where this is
>= 0 to decide as it does.
)doc")
      .def("__repr__", [](const Dataset& d) {
        return "<plies.Dataset " + std::to_string(d.num_episodes()) + " episodes, " + std::to_string(d.num_readings()) +
               " readings x " + std::to_string(d.num_channels()) + " channels, " + std::to_string(d.num_classes()) +
               " classes" + (d.is_simulated() ? ", simulated>" : ">");
      });

  m.def(
      "read_dataset",
      [](const std::filesystem::path& file) {
        const std::string path = file.string();
        auto ds = std::make_unique<Dataset>();
        {
          py::gil_scoped_release nogil;
          *ds = read_dataset(path);
        }
        return ds;
      },
      "path"_a, R"doc(
Reads and checks a plies dataset file (HDF5); returns a plies.Dataset.
Raises plies.Error naming the file and what was wrong.
)doc");
  m.def(
      "write_dataset",
      [](const std::filesystem::path& path, const Dataset& ds) {
        py::gil_scoped_release nogil;
        write_dataset(ds, path.string());
      },
      "path"_a, "dataset"_a, R"doc(
Checks `dataset` and writes it to `path` atomically (a temporary file, then a
rename): any HDF5 tool (h5py, pandas) reads it, and so does every plies
command. Arrays can be passed directly (the second form below, with the
arguments of plies.Dataset).
Raises plies.Error naming what is wrong.
)doc");
  m.def(
      "write_dataset",
      [](const std::filesystem::path& path, py::object readings, py::object episode_offsets, py::object labels,
         std::vector<std::string> classes, std::vector<std::string> channels, double rate_hz, py::object timestamps,
         py::object reading_labels, py::object groups, py::dict episode_meta, std::string source) {
        const Dataset ds = make_dataset(readings, episode_offsets, labels, std::move(classes), std::move(channels),
                                        rate_hz, timestamps, reading_labels, groups, episode_meta, std::move(source));
        py::gil_scoped_release nogil;
        write_dataset(ds, path.string());
      },
      "path"_a, "readings"_a, "episode_offsets"_a, "labels"_a, "classes"_a, "channels"_a, "rate_hz"_a,
      "timestamps"_a = py::none(), "reading_labels"_a = py::none(), "groups"_a = py::none(),
      "episode_meta"_a = py::dict(), "source"_a = "",
      "The same from arrays: write_dataset(path, readings, episode_offsets, labels, classes, channels, rate_hz, ...),\n"
      "with the arguments of plies.Dataset.");
}
