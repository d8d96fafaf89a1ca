// Predict side of the classical classifiers (kNN, SVM, logistic regression,
// random forest). The CV runner evaluates with these exact objects and the
// engine deploys them: what is measured is what is deployed.
//
// Letters: C channels (features), K classes, n readings.
#pragma once

#include <cstddef>
#include <memory>
#include <string>
#include <vector>

#include "infer/training_baseline.hpp"
#include "infer/model_file.hpp"

namespace plies {

// z = (x - mean) / scale, fitted on the training split only (models/).
struct Scaler {
  std::vector<float> mean;   // [C]
  std::vector<float> scale;  // [C], std with zeros replaced by 1 (as scikit-learn)
  void apply(const float* x, float* z) const noexcept {
    for (std::size_t c = 0; c < mean.size(); ++c) z[c] = (x[c] - mean[c]) / scale[c];
  }
};

// Reads a model file's scaler ([C] means and scales) and refuses one that
// would turn every reading into NaN or inf: a non-finite mean, a scale that
// is not finite and positive. Throws plies::Error naming the file.
Scaler read_scaler(const ModelFile& f, int64_t C);

// One fitted classifier over standardised readings.
class ClassicalPredictor {
 public:
  virtual ~ClassicalPredictor() = default;
  virtual std::string kind() const = 0;  // "knn", "svm", "logreg", "forest"
  virtual std::size_t num_features() const = 0;
  virtual std::size_t num_classes() const = 0;
  // z: one standardised reading [C]; proba: [K], sums to 1. Makes no heap
  // allocation (the engine calls it at 400 Hz); any scratch lives in members
  // sized at construction, so one predictor serves one thread at a time.
  virtual void predict_proba(const float* z, float* proba) const noexcept = 0;
  // Batch form: Z [n, C] row-major, P [n, K]. May use threads and allocate.
  virtual void predict_proba_batch(const float* Z, std::size_t n, float* P) const;
  // The predicted class: scikit-learn's rule for the model (argmax of proba,
  // ties to the smallest class index, unless the model says otherwise).
  virtual int predict(const float* z) const noexcept;
  // Both at once: writes proba [K] and returns predict(z)'s label, computing
  // the probabilities once. The default is the argmax rule of the default
  // predict(), so a model that overrides predict() overrides this too (kNN,
  // SVM); tests/infer/test_engine.cpp checks the two agree for every kind.
  virtual int predict_with_proba(const float* z, float* proba) const noexcept;
  // Batch form of predict: Z [n, C], out [n]. May use threads and allocate;
  // the default calls predict() per reading.
  virtual void predict_batch(const float* Z, std::size_t n, int* out) const;
  // Writes tensors and config entries (under this->kind()) into `m`.
  virtual void save(ModelFile& m) const = 0;

  // Threads predict_proba_batch may use (default 1; the CV runner runs folds
  // in parallel instead).
  void set_threads(int threads) { threads_ = threads < 1 ? 1 : threads; }
  int threads() const { return threads_; }

 protected:
  int threads_ = 1;
};

// A whole deployable classical model: scaler + predictor + names.
struct ClassicalModel {
  std::string spec;                   // e.g. "knn:k=10,weights=distance"
  std::vector<std::string> classes;   // [K]
  std::vector<std::string> channels;  // [C]
  Scaler scaler;
  std::unique_ptr<ClassicalPredictor> predictor;
  TrainingBaseline baseline;          // the training data's no-contact field (empty: unknown)
};

void save_classical_model(const ClassicalModel& m, const std::string& path);
// Reads any classical kind; rejects deep models or damaged files naming the file.
ClassicalModel load_classical_model(const std::string& path);
// The same from a file already read (messages name f.path).
ClassicalModel classical_model_from_file(const ModelFile& f);
// knn, svm, logreg or forest.
bool is_classical_kind(const std::string& kind);
// Throws Error naming f.path unless f is a classical model: a classical kind,
// and a config whose family says so too (every reader checks both the same
// way, so a damaged file is refused by all of them or by none).
void require_classical_file(const ModelFile& f);
// Rebuilds the predictor of `m.kind` from a model file (dispatch on kind).
std::unique_ptr<ClassicalPredictor> load_classical_predictor(const ModelFile& m);

}  // namespace plies
