// What a grasp policy may do with the hand: the action primitives of the
// reference work (lower by d_vert, slide by d_slide, lift by d_lift, close,
// open, the final 4 cm lift) and the ReSkin readings while the hand holds.
// policy/trial_world.hpp implements it in simulation; a robot driver would
// implement it over ROS or a serial link, and the policies would not change.
#pragma once

#include <cstddef>

namespace plies::policy {

class Gripper {
 public:
  virtual ~Gripper() = default;
  // Open, back to the start pose (30 degrees pitch, start height, away from the stack).
  virtual void move_to_start() = 0;
  // Lower by d_vert_mm from the start height (negative: raise).
  virtual void lower(double d_vert_mm) = 0;
  // Slide towards the stack by d_slide_mm: the lower tip enters the stack.
  virtual void slide(double d_slide_mm) = 0;
  // Lift by d_lift_mm (before the close; the reference work's third move).
  virtual void lift(double d_lift_mm) = 0;
  // Close the fingertips: the grasp starts and readings flow.
  virtual void close() = 0;
  // The next ReSkin reading (channels() floats) while holding, until the
  // hold ends (about 160 readings at 400 Hz); false when it has ended.
  virtual bool next_reading(float* reading) = 0;
  virtual std::size_t channels() const = 0;
  virtual double rate_hz() const = 0;
  // Open the fingertips (release whatever is held).
  virtual void open() = 0;
  // The final lift that ends a trial (the reference work: 4 cm).
  virtual void final_lift(double mm) = 0;
};

// Start height of the gripper (mm above the table): d_vert = start - height.
inline constexpr double kStartHeightMm = 40.0;
// The final lift of a trial.
inline constexpr double kFinalLiftMm = 40.0;

}  // namespace plies::policy
