// The geometry of grasping into a folded cloth stack: which heights of the
// lower fingertip end up pinching how many layers. One piece of code for the
// simulated trial world (the truth, with its own noise on top) and for the
// belief policy (its model of the world, with unknown thickness and offset).
//
// Heights are mm above the table, of the lower fingertip's tip as it slides
// in. Layer 1 is the top layer. Gap k is the gap under layer k:
//   g_k = base + sum_{i > k} t_i          (g_0 = the stack's top surface)
// A folded edge is round: a tip that meets layer k in its lower part
// (fraction `fold_capture` of its thickness) slides under it, one that meets
// it higher glances over it. So the heights that pinch exactly k layers are
//   band_k = [g_k - (1 - c) t_{k+1},  g_k + c t_k)     (c = fold_capture)
// band_0 runs to +inf, band_N (every layer) down to -inf.
#pragma once

#include <cstddef>
#include <vector>

namespace plies::policy {

struct Band {
  double lo, hi;  // [lo, hi) mm; lo = -inf for the last band, hi = +inf for band 0
  double center() const;  // middle of a finite band; the finite edge -/+ 2 mm otherwise
};

// thickness_mm: layer thicknesses, top layer first (N >= 1). Returns N + 1
// bands, index = layers pinched.
std::vector<Band> capture_bands(const std::vector<double>& thickness_mm, double base_mm, double fold_capture);

// The same for N layers of equal thickness (the belief policy's hypotheses).
std::vector<Band> capture_bands_uniform(int layers, double thickness_mm, double base_mm, double fold_capture);

// P(pinch k | commanded height h) when the actual height is h + N(0, sd^2):
// p[k] = Phi((hi_k - h) / sd) - Phi((lo_k - h) / sd). p has bands.size() entries.
void pinch_probabilities(const std::vector<Band>& bands, double h, double sd, double* p);

// Standard normal CDF.
double normal_cdf(double x);

}  // namespace plies::policy
