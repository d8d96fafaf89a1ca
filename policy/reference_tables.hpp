// The reference work's physical results (thesis Tables 3.2 and 3.3, 10
// trials per cell), to print beside plies' simulated cells: the five
// reference methods, the image ones included (random-image, feedback-image).
#pragma once

#include <string>

namespace plies::policy {

struct ReferenceCell {
  const char* cloth;   // plies cloth name
  const char* method;  // plies method name
  int layers;
  int successes, prediction_failures, grasp_failures;  // out of 10; prediction -1 = "-" (no classifier)
  double attempts_mean, attempts_std;                  // std -1: "1 (fixed)"
};

inline constexpr ReferenceCell kReferenceCells[] = {
    {"gray_towel", "fixed-open-loop", 1, 6, -1, 4, 1, -1},
    {"gray_towel", "random-image", 1, 5, 5, 0, 1.8, 0.7},
    {"gray_towel", "random-tactile", 1, 6, 3, 1, 4.8, 2.8},
    {"gray_towel", "feedback-image", 1, 8, 2, 0, 2.3, 0.8},
    {"gray_towel", "feedback-tactile", 1, 10, 0, 0, 3.1, 1.0},
    {"white_towel", "feedback-image", 1, 3, 5, 2, 1.6, 0.5},
    {"white_towel", "feedback-tactile", 1, 8, 0, 2, 2.3, 0.8},
    {"patterned_cloth", "feedback-image", 1, 2, 8, 0, 5.1, 4.3},
    {"patterned_cloth", "feedback-tactile", 1, 7, 2, 1, 4.6, 3.2},
    {"gray_towel", "fixed-open-loop", 2, 7, -1, 3, 1, -1},
    {"gray_towel", "random-image", 2, 6, 1, 3, 5.3, 3.0},
    {"gray_towel", "random-tactile", 2, 4, 4, 2, 6.0, 3.0},
    {"gray_towel", "feedback-image", 2, 9, 0, 1, 4.7, 0.9},
    {"gray_towel", "feedback-tactile", 2, 7, 1, 2, 6.4, 2.6},
    {"white_towel", "feedback-image", 2, 0, 8, 2, 9.2, 1.8},
    {"white_towel", "feedback-tactile", 2, 4, 2, 4, 5.0, 3.4},
    {"patterned_cloth", "feedback-image", 2, 0, 10, 0, 10.0, 0.0},
    {"patterned_cloth", "feedback-tactile", 2, 1, 3, 6, 6.4, 3.6},
};

// The reference's cell, or nullptr where it ran no such trials.
inline const ReferenceCell* reference_cell(const std::string& cloth, const std::string& method, int layers) {
  for (const auto& c : kReferenceCells)
    if (cloth == c.cloth && method == c.method && layers == c.layers) return &c;
  return nullptr;
}

}  // namespace plies::policy
