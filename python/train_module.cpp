// plies._train: plies.cv and plies.train for Python, over the same library
// calls as `plies cv` and `plies train` (cli/cmd_cv.cpp, cli/cmd_train.cpp):
// same SPEC strings, same splits, same defaults, same model file. Links
// LibTorch (the deep models), so plies/__init__.py imports it on first use.
// The GIL is released while a run fits and scores; the results come back as
// the dict `plies cv --json` writes, and a summary dict for train.
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "models/deep_spec.hpp"
#include "models/spec.hpp"
#include "python/keyword_spelling.hpp"
#include "python/sigint_stop.hpp"
#include "src/atomic_file.hpp"
#include "src/dataset.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/number_text.hpp"
#include "src/splits.hpp"
#include "train/baseline.hpp"
#include "train/cv.hpp"
#include "train/deep_eval.hpp"
#include "train/deep_trainer.hpp"
#include "train/fold.hpp"
#include "train/image_trainer.hpp"

namespace py = pybind11;
using namespace pybind11::literals;

namespace plies::python {
namespace {

// The dataset argument: a file name (read here, without the GIL) or a
// plies.Dataset from plies._engine (used in place; the caller's object keeps
// it alive for the call).
struct DataArg {
  std::optional<Dataset> owned;
  const Dataset* given = nullptr;
  std::string path;  // "" for an in-memory dataset
  const Dataset& get() const { return owned ? *owned : *given; }
  std::string where() const {  // for messages
    return !path.empty() ? path : given && !given->file.empty() ? given->file : "data";
  }
};
// A file name given as str or os.PathLike; nullopt for anything else.
std::optional<std::string> path_of(py::handle v) {
  if (!py::isinstance<py::str>(v) && !py::hasattr(v, "__fspath__")) return std::nullopt;
  return py::module_::import("os").attr("fspath")(v).cast<std::string>();
}

DataArg data_arg(py::handle data) {
  DataArg a;
  if (const auto path = path_of(data)) {
    a.path = *path;
    py::gil_scoped_release nogil;
    a.owned = read_dataset(a.path);
  } else if (py::isinstance<Dataset>(data)) {
    a.given = &data.cast<const Dataset&>();
  } else {  // pybind's cast had said "Unable to cast Python instance to C++ type", naming nothing
    throw py::type_error("data takes a dataset file name (str or os.PathLike) or a plies.Dataset, not " +
                         std::string(py::str(py::type::of(data).attr("__name__"))));
  }
  return a;
}

// A keyword option: what it takes (for the message when a value is not
// that) and how it is stored.
struct Setter {
  const char* takes;
  std::function<void(py::handle)> set;
};
using Setters = std::map<std::string, Setter>;

template <class T>
Setter option(T& dst) {
  if constexpr (std::is_same_v<T, bool>)  // strictly: pybind11's converting cast took None, 2 and 0.5
    return {"True or False", [&dst](py::handle v) {
              if (!py::isinstance<py::bool_>(v) && std::string(py::str(py::type::of(v).attr("__name__"))) != "bool_")
                throw py::cast_error();
              dst = v.cast<bool>();
            }};
  else if constexpr (std::is_same_v<T, int>) return {"a whole number", [&dst](py::handle v) { dst = v.cast<int>(); }};
  else if constexpr (std::is_same_v<T, double>) return {"a number", [&dst](py::handle v) { dst = v.cast<double>(); }};
  else  // a file name: str or os.PathLike
    return {"a path (str or os.PathLike)",
            [&dst](py::handle v) { dst = py::module_::import("os").attr("fspath")(v).cast<std::string>(); }};
}

// A named argument of train or cv (seed, train_frac, folds, ...) read from its
// Python value (pybind gives each its default), a wrong type answered as a
// keyword option's is ("seed takes a whole number in 0..2^64-1, not -1"):
// typed pybind arguments had answered it with the overload list. None is
// nullopt where the default is None (threads, folds, vote), else refused.
template <class T>
std::optional<T> argument(const char* name, py::handle v, bool none_allowed = false) {
  T out{};
  Setter s;
  if constexpr (std::is_same_v<T, uint64_t> || std::is_same_v<T, long long>)
    s = {std::is_same_v<T, uint64_t> ? "a whole number in 0..2^64-1" : "a whole number", [&out](py::handle x) {
           if (py::isinstance<py::bool_>(x)) throw py::cast_error();  // True is not a seed
           out = x.cast<T>();
         }};
  else if constexpr (std::is_same_v<T, std::string>)
    s = {"a str", [&out](py::handle x) {
           if (!py::isinstance<py::str>(x)) throw py::cast_error();
           out = x.cast<std::string>();
         }};
  else
    s = option(out);
  if (v.is_none() && none_allowed) return std::nullopt;
  try {
    if (v.is_none()) throw py::cast_error();
    s.set(v);
  } catch (const py::cast_error&) {
    throw UsageError(std::string(name) + " takes " + s.takes + ", not " + std::string(py::repr(v)));
  }
  return out;
}

// Applies each keyword with its setter (from `set`, then `extra`); an
// unknown one is a UsageError with message(key, the known names), a value
// of another type one that names the keyword and what it takes.
template <class Message>
void apply_keywords(const py::kwargs& kw, const Setters& set, const Setters& extra, Message message) {
  for (auto [k, v] : kw) {
    const std::string key = py::str(k);
    const Setter* s = nullptr;
    if (auto it = set.find(key); it != set.end()) s = &it->second;
    else if (auto jt = extra.find(key); jt != extra.end()) s = &jt->second;
    if (s) {
      try {
        s->set(v);
      } catch (const py::error_already_set&) {  // os.fspath of a non-path
        throw UsageError(key + " takes " + s->takes + ", not " + std::string(py::repr(v)));
      } catch (const py::cast_error&) {
        throw UsageError(key + " takes " + s->takes + ", not " + std::string(py::repr(v)));
      }
    } else {
      std::string known;
      for (const auto& [name, f] : set) known += (known.empty() ? "" : ", ") + name;
      for (const auto& [name, f] : extra) known += ", " + name;
      throw UsageError(message(key, known));
    }
  }
}

// Deep training options by their CLI names with '_' for '-' (epochs,
// burn_in, aug_noise, ...); an unknown one is a UsageError listing them.
// names_only: the names are checked, no value is read or set.
void set_deep_options(DeepTrainOptions& o, const py::kwargs& kw, bool checkpointing, bool names_only = false) {
  Setters set = {
      {"epochs", option(o.epochs)},           {"batch", option(o.batch)},
      {"lr", option(o.lr)},                   {"window", option(o.window)},
      {"stride", option(o.stride)},           {"burn_in", option(o.burn_in)},
      {"patience", option(o.patience)},       {"val_frac", option(o.val_frac)},
      {"clip", option(o.clip)},               {"weight_decay", option(o.weight_decay)},
      {"aug_offset", option(o.aug_offset)},   {"aug_gain", option(o.aug_gain)},
      {"aug_noise", option(o.aug_noise)},     {"balanced", option(o.balanced)},
  };
  Setters ckpt = {
      {"checkpoint", option(o.checkpoint)}, {"resume", option(o.resume)}, {"metrics", option(o.metrics_log)}};
  if (names_only)
    for (Setters* s : {&set, &ckpt})
      for (auto& entry : *s) entry.second.set = [](py::handle) {};
  apply_keywords(kw, set, checkpointing ? ckpt : Setters{}, [](const std::string& key, const std::string& known) {
    // The function's own arguments (folds, scheme, group_column, ...) are bound by name before this: say so,
    // as a misspelt one lands here.
    return "unknown option '" + key + "': not an argument of this function (help() lists them), nor a deep "
           "training option: " + known;
  });
}

// resnet18's options by keyword: the SPEC's recipe, then those of the deep
// options that apply to it (as `plies train --model resnet18` takes
// --epochs, --batch, ...) and `weights`. A deep option that does not apply
// (window, aug_noise, ...) is a UsageError, never silently ignored.
ImageTrainOptions image_options(const ModelSpec& spec, const py::kwargs& kw, bool checkpointing) {
  ImageTrainOptions o = image_options_from_spec(spec);
  const Setters set = {
      {"epochs", option(o.epochs)},     {"batch", option(o.batch)},       {"lr", option(o.lr)},
      {"patience", option(o.patience)}, {"val_frac", option(o.val_frac)}, {"weights", option(o.weights)},
  };
  const Setters ckpt = {
      {"checkpoint", option(o.checkpoint)}, {"resume", option(o.resume)}, {"metrics", option(o.metrics_log)}};
  apply_keywords(kw, set, checkpointing ? ckpt : Setters{}, [](const std::string& key, const std::string& known) {
    return "'" + key + "' does not apply to resnet18 (an image model); its options are: " + known;
  });
  check_image_train_options(o);
  return o;
}

// The keywords of a tactile model, refusing `weights` as the CLI refuses --weights.
const py::kwargs& without_weights(const ModelSpec& spec, const py::kwargs& kw) {
  if (kw.contains("weights"))
    throw UsageError("weights is for resnet18 (torchvision weights); " + spec.name + " has none to load");
  return kw;
}

// The options of `spec` by keyword into `deep` / `img`, as `plies train` and
// `plies cv` take them: a classical model takes none (its SPEC holds its
// parameters), so a training option given to one is refused, never ignored.
void model_options(const ModelSpec& spec, const py::kwargs& kw, bool checkpointing, DeepTrainOptions& deep,
                   ImageTrainOptions& img) {
  if (is_image_model(spec.name)) {
    img = image_options(spec, kw, checkpointing);
    if (img.resume && img.checkpoint.empty()) throw UsageError("resume=True needs checkpoint=FILE to resume from");
    return;
  }
  if (!is_deep_model(spec.name)) {
    // A misspelt keyword is named as such; a training option, of any value, as not applying.
    DeepTrainOptions unused;
    set_deep_options(unused, without_weights(spec, kw), checkpointing, /*names_only=*/true);
    if (!kw.empty())
      throw UsageError(std::string(py::str(kw.begin()->first)) + " does not apply to " + spec.name +
                       " (a classical model: its SPEC holds its parameters, e.g. knn:k=10)");
    return;
  }
  set_deep_options(deep, without_weights(spec, kw), checkpointing);
  if (deep.resume && deep.checkpoint.empty()) throw UsageError("resume=True needs checkpoint=FILE to resume from");
}

void check_threads(long long threads) {
  if (threads < 0 || threads > 1024) throw UsageError("threads must be in 0..1024, not " + std::to_string(threads));
}

py::object to_python(const nlohmann::json& j) { return py::module_::import("json").attr("loads")(j.dump()); }

nlohmann::json held_out_json(const Evaluation& ev, std::size_t episodes) {
  return {{"episodes", episodes},
          {"reading_balanced_accuracy", ev.reading.balanced_accuracy()},
          {"episode_balanced_accuracy", ev.episode.balanced_accuracy()},
          {"rule", episode_rule_name(ev.rule)}};
}

// `plies train`: the split, fit, held-out score and model file of
// cli/cmd_train.cpp, returning what it prints.
py::object train(const std::string& spec, py::object data, py::object output_path, py::object train_frac_arg,
                 py::object seed_arg, py::object group_column_arg, py::object threads_arg, py::object progress_arg,
                 const py::kwargs& kw) {
  const double train_frac = *argument<double>("train_frac", train_frac_arg);
  const uint64_t seed = *argument<uint64_t>("seed", seed_arg);
  const std::string group_column = *argument<std::string>("group_column", group_column_arg);
  const std::optional<long long> threads = argument<long long>("threads", threads_arg, true);
  const bool progress = *argument<bool>("progress", progress_arg);
  const ModelSpec ms = ModelSpec::parse(spec);
  check_model_spec(spec);
  const bool image = is_image_model(ms.name);
  DeepTrainOptions deep;
  ImageTrainOptions img;
  model_options(ms, kw, true, deep, img);
  deep.progress = img.progress = progress;
  if (!(train_frac > 0.0 && train_frac <= 1.0)) throw UsageError("train_frac must be in (0, 1], not " + number_text(train_frac));
  if (threads) check_threads(*threads);
  const std::optional<std::string> given = path_of(output_path);
  if (!given) throw UsageError("output takes a path (str or os.PathLike), not " + std::string(py::repr(output_path)));
  const std::string output = *given;
  if (output.empty()) throw UsageError("output: a model file name is required");
  DataArg d = data_arg(data);
  std::vector<std::string> inputs;
  if (!d.path.empty()) inputs.push_back(d.path);
  // A plies.Dataset read from a file: that file is an input too (output= its
  // name had written the model over the user's dataset).
  if (d.given && !d.given->file.empty()) inputs.push_back(d.given->file);
  if (image && !img.weights.empty()) inputs.push_back(img.weights);
  check_outputs_spare_inputs({{"output", output},
                              {"metrics", image ? img.metrics_log : deep.metrics_log},
                              {"checkpoint", image ? img.checkpoint : deep.checkpoint}},
                             inputs);
  nlohmann::json r;
  {
    const SigintStops stops;  // Ctrl-C stops at the next batch, fold or tree: KeyboardInterrupt
    py::gil_scoped_release nogil;
    const Dataset& ds = d.get();
    if (image) require_frames(ds, d.where());
    const auto sizes = labelled_sizes(ds);
    r["unlabelled_episodes"] = unlabelled_episodes(sizes);  // left out of training, reported
    episode_groups(ds, group_column);  // an unknown column is refused even with train_frac=1, as the CLI refuses it
    const Split split = train_split(ds, sizes, train_frac, seed, group_column);
    r["train_episodes"] = split.train;
    r["test_episodes"] = split.test;
    r["simulated"] = ds.is_simulated();
    r["output"] = output;
    if (image) {  // as `plies train --model resnet18`
      img.seed = seed;
      img.threads = threads ? int(*threads) : 0;
      const ImageModel m = train_image_model(ds, split.train, img);
      r["spec"] = ms.str();
      r["deep"] = true;
      r["image"] = true;
      r["weights_source"] = m.weights_source;
      r["training"] = m.training;
      if (!split.test.empty()) {
        const Evaluation ev = evaluate_image(m, ds, split.test, kDefaultEpisodeRule,
                                             d.where(), img.threads);
        r["held_out"] = held_out_json(ev, split.test.size());
        r["held_out"]["sample"] = "frame";  // what reading_balanced_accuracy scores here, as in plies.cv's dict
      }
      throw_if_stop_requested();  // a Ctrl-C during the held-out evaluation: no file
      save_image_model(m, output);
    } else if (is_deep_model(ms.name)) {
      deep.seed = seed;
      deep.group_column = group_column;
      deep.threads = threads ? int(*threads) : 0;
      const DeepArch arch = deep_arch_from_spec(ms, int(ds.num_channels()), int(ds.num_classes()));
      DeepModel m = train_deep(ds, split.train, arch, deep, ms.str());
      record_left_out(m, unlabelled_episodes(sizes));
      m.baseline = training_baseline(ds, split.train);  // as plies train: for the live loop's drift check
      r["spec"] = m.spec;
      r["deep"] = true;
      r["training"] = m.training;
      if (!split.test.empty()) r["held_out"] = held_out_json(evaluate_deep(m, ds, split.test), split.test.size());
      throw_if_stop_requested();
      save_deep_model(m, output);
    } else {
      ClassicalModel m = fit_classical_model(ds, split.train, spec, seed, threads ? int(*threads) : 1);
      m.baseline = training_baseline(ds, split.train);  // as plies train: for the live loop's drift check
      std::size_t n_train = 0;
      for (auto e : split.train) n_train += sizes[e];
      r["spec"] = m.spec;
      r["deep"] = false;
      r["train_readings"] = n_train;
      if (!split.test.empty()) r["held_out"] = held_out_json(evaluate_classical(m, ds, split.test), split.test.size());
      throw_if_stop_requested();
      save_classical_model(m, output);
    }
  }
  return to_python(r);
}

// `plies cv`: run_cv with the deep fold function cli/cmd_cv.cpp installs.
py::object cv(const std::string& spec, py::object data, py::object folds_arg, py::object scheme_arg,
              py::object train_frac_arg, py::object seed_arg, py::object group_column_arg, py::object rule_arg,
              py::object vote_arg, py::object threads_arg, py::object progress_arg, const py::kwargs& kw) {
  const std::optional<long long> folds = argument<long long>("folds", folds_arg, true);
  const std::string scheme = *argument<std::string>("scheme", scheme_arg);
  const double train_frac = *argument<double>("train_frac", train_frac_arg);
  const uint64_t seed = *argument<uint64_t>("seed", seed_arg);
  const std::string group_column = *argument<std::string>("group_column", group_column_arg);
  const std::string rule = *argument<std::string>("rule", rule_arg);
  const std::optional<long long> vote = argument<long long>("vote", vote_arg, true);
  const long long threads_given = *argument<long long>("threads", threads_arg);
  check_threads(threads_given);
  const int threads = int(threads_given);
  const bool progress = *argument<bool>("progress", progress_arg);
  CvOptions opt;
  opt.spec = spec;
  opt.split.scheme = parse_split_scheme(scheme);
  const long long n_folds = folds ? *folds : (opt.split.scheme == SplitScheme::Paper ? 100 : 5);
  if (n_folds < 1 || std::size_t(n_folds) > kMaxFolds)
    throw UsageError("folds must be in [1, " + std::to_string(kMaxFolds) + "], not " + std::to_string(n_folds));
  opt.split.folds = std::size_t(n_folds);
  opt.split.train_frac = train_frac;
  opt.split.seed = seed;
  opt.group_column = group_column;
  if (!parse_episode_rule(rule, opt.rule))
    throw UsageError("rule: '" + rule + "' is not one of " + std::string(kEpisodeRuleNames));
  if (vote && (*vote < 1 || std::size_t(*vote) > kMaxVoteWindow))
    throw UsageError("vote must be 1.." + std::to_string(kMaxVoteWindow) + " predictions, not " + std::to_string(*vote));
  opt.vote_window = vote ? std::size_t(*vote) : 0;
  opt.threads = threads;
  opt.progress = progress;
  check_model_spec(spec);
  const ModelSpec ms = ModelSpec::parse(spec);
  const bool image = is_image_model(ms.name);
  DeepTrainOptions deep;
  auto img = std::make_shared<ImageTrainOptions>();
  model_options(ms, kw, false, deep, *img);
  deep.progress = img->progress = progress;
  deep.group_column = group_column;  // early stopping grouped as the CV around it
  if (image && opt.vote_window)
    throw UsageError("vote is for tactile models: a resnet18 decides over an episode's frames");
  DataArg d = data_arg(data);
  nlohmann::json j;
  {
    const SigintStops stops;  // Ctrl-C stops at the next fold, batch or tree: KeyboardInterrupt
    py::gil_scoped_release nogil;
    const Dataset& ds = d.get();
    if (image) {  // as `plies cv --model resnet18`: frames are the first level
      require_frames(ds, d.where());
      opt.sample = "frame";
      opt.fold_fn = [&ds, spec, threads, img, r = opt.rule](const Split& s, uint64_t fold_seed) {
        return run_fold(ds, spec, s, fold_seed, threads, DeepTrainOptions{}, r, img.get()).eval;
      };
    } else if (is_deep_spec(spec))
      opt.fold_fn = [&ds, spec, threads, deep, r = opt.rule, v = opt.vote_window](const Split& s, uint64_t fold_seed) {
        return run_fold(ds, spec, s, fold_seed, threads, deep, r, nullptr, v).eval;
      };
    CvResult res = run_cv(ds, opt);
    res.data = !d.path.empty() || !d.given ? d.path : d.given->file;  // a Dataset read from a file names it
    j = cv_json(res);
  }
  return to_python(j);
}

}  // namespace
}  // namespace plies::python

PYBIND11_MODULE(_train, m) {
  using namespace plies;
  using namespace plies::python;
  m.doc() = "plies' cross-validation and training (links LibTorch). Use plies.cv and plies.train.";

  // The exception classes live in plies._engine so that one `except plies.Error` catches both modules' errors.
  py::module_ engine = py::module_::import("plies._engine");
  static py::object error = engine.attr("Error"), usage_error = engine.attr("UsageError");
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      PyErr_SetString(error.ptr(), keyword_spelling(e.what()).c_str());
    } catch (const UsageError& e) {
      PyErr_SetString(usage_error.ptr(), keyword_spelling(e.what()).c_str());
    } catch (const Interrupted&) {  // Ctrl-C in train or cv (python/sigint_stop.hpp)
      // Through Python's signal machinery, so a handler of the user's
      // (signal.signal(SIGINT, f)) runs as for any Ctrl-C; KeyboardInterrupt
      // when it raises nothing else.
      PyErr_SetInterrupt();
      if (PyErr_CheckSignals() == 0 && !PyErr_Occurred()) PyErr_SetNone(PyExc_KeyboardInterrupt);
    }
  });

  // train and cv take their named arguments as Python objects (argument<T>
  // above, for its messages), so pybind's own signature would call each an
  // `object`: each docstring opens with the real one instead.
  py::options options;
  options.disable_function_signatures();
  m.def("train", &train, "spec"_a, "data"_a, "output"_a, py::kw_only(), "train_frac"_a = 0.95, "seed"_a = 0,
        "group_column"_a = "", "threads"_a = py::none(), "progress"_a = false, R"doc(train(spec: str, data, output, *, train_frac: float = 0.95, seed: int = 0, group_column: str = '', threads: int | None = None, progress: bool = False, **options) -> dict

Trains a model and writes its native file, as `plies train --model SPEC DATA -o OUTPUT`.

spec: a model SPEC, classical ("knn:k=10,weights=distance", "svm:C=1", "logreg",
    "forest:trees=100") or deep ("mlp", "cnn", "lstm", "bilstm", "gru",
    "cnn-lstm:conv=4,hidden=256,rnn=2", "cnn-gru"), or the image baseline
    ("resnet18", "resnet18:input=56"), which trains on the data's camera frames.
data: a dataset file name or a plies.Dataset.
output: the model file to write (plies.Engine(output) loads it; a resnet18 file is for
    `plies evaluate`, `plies predict` and the image policies, not the tactile engine).
train_frac: per-class share of the episodes to train on (1 = all); the rest is held out and scored.
group_column: how episodes group ("" = the stored groups, else each episode; "episode", "groups"
    or a per-episode metadata column): the held-out share and a deep model's validation split
    take whole groups, as --group-column.
seed: seed of the split and the model. threads: fitting threads (classical, default 1) or
    LibTorch intra-op threads (deep, default all cores).
Deep models take the training options of `plies train --help` by keyword, '-' written '_':
    epochs, batch, lr, window, stride, burn_in, patience, val_frac, clip, weight_decay,
    aug_offset, aug_gain, aug_noise, balanced (False = --no-balance), checkpoint, resume, metrics.
resnet18 takes epochs, batch, lr, patience, val_frac, checkpoint, resume, metrics and
    weights (torchvision ResNet-18 weights, as --weights; default: from scratch).
Returns a dict: spec, deep, train_episodes, test_episodes, unlabelled_episodes (left out),
    held_out {episodes, reading_balanced_accuracy, episode_balanced_accuracy, rule} when
    train_frac < 1, training (deep: epochs_run, best_val_bacc, ...) or train_readings (classical).
    resnet18 adds image=True and weights_source, and held_out's sample="frame" says that
    reading_balanced_accuracy scores camera frames.
Releases the GIL while it runs. Raises plies.UsageError for a bad SPEC or option, plies.Error for bad data.
)doc");
  m.def("cv", &cv, "spec"_a, "data"_a, py::kw_only(), "folds"_a = py::none(), "scheme"_a = "paper",
        "train_frac"_a = 0.8, "seed"_a = 0, "group_column"_a = "", "rule"_a = episode_rule_name(kDefaultEpisodeRule),
        "vote"_a = py::none(), "threads"_a = 0, "progress"_a = false, R"doc(cv(spec: str, data, *, folds: int | None = None, scheme: str = 'paper', train_frac: float = 0.8, seed: int = 0, group_column: str = '', rule: str = 'log-proba', vote: int | None = None, threads: int = 0, progress: bool = False, **options) -> dict

Cross-validates a model with episode-grouped splits, as `plies cv --model SPEC DATA --json FILE`.

spec: a model SPEC (see plies.train). data: a dataset file name or a plies.Dataset.
folds: default 100 for scheme "paper", 5 otherwise. scheme: "paper", "group-kfold" or
    "stratified-group-kfold". train_frac: "paper" only. group_column: "" (the stored
    groups if the data has them, else episodes), "episode", "groups" or a per-episode
    metadata column. rule: the episode decision reported first
    ("log-proba", "mode", "mean-proba", "last"; every rule is scored).
vote: decide each episode over its last M labelled predictions, as `plies run --vote M`
    and the grasp policy (M = 160, rule="mode") do; default None: over the whole episode.
threads: worker threads (0 = all cores). Deep models take the training options of plies.train
    by keyword (epochs=..., window=..., ...), resnet18 its options (epochs, batch, lr, patience,
    val_frac, weights); resnet18 scores camera frames as the first level (sample="frame").
Returns the dict `plies cv --json` writes: "reading" and "episode" (balanced_accuracy
    {mean, std} over folds, confusion matrices, per-class accuracy; episode: per rule too),
    "per_fold" (each fold's scores and test episodes), "folds", "model", "scheme", ...
Releases the GIL while it runs.
)doc");
}
