// The classical factory: one branch per model family (keep it a plain if-chain).
#include "models/classical.hpp"

#include "models/forest.hpp"
#include "models/knn.hpp"
#include "models/logreg.hpp"
#include "models/svm.hpp"
#include "src/error.hpp"

namespace plies {

bool is_classical(const std::string& name) {
  return name == "knn" || name == "svm" || name == "logreg" || name == "forest";
}

void check_classical_spec(const ModelSpec& spec) {
  if (spec.name == "knn") return (void)knn_options(spec);
  if (spec.name == "svm") return (void)svm_options(spec);
  if (spec.name == "logreg") return (void)logreg_options(spec);
  if (spec.name == "forest") return (void)forest_options(spec);
  throw UsageError("unknown model '" + spec.name + "' (known classical models: knn, svm, logreg, forest)");
}

std::unique_ptr<ClassicalPredictor> fit_classical(const ModelSpec& spec, const float* Z, const int32_t* y,
                                                  std::size_t n, std::size_t C, std::size_t K, uint64_t seed,
                                                  int threads) {
  if (spec.name == "knn") return fit_knn(knn_options(spec), Z, y, n, C, K);
  if (spec.name == "svm") return fit_svm(svm_options(spec), Z, y, n, C, K, seed, threads);
  if (spec.name == "logreg") return fit_logreg(logreg_options(spec), Z, y, n, C, K);
  if (spec.name == "forest") return fit_forest(forest_options(spec), Z, y, n, C, K, seed, threads);
  throw UsageError("unknown model '" + spec.name + "' (known classical models: knn, svm, logreg, forest)");
}

}  // namespace plies
