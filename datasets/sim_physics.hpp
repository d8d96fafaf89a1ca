// Internals of the simulator shared by simulator.cpp, sim_physics.cpp and the
// tests: the sensor constants and the per-board (sensor instance) model.
// Every constant is listed with its source in docs/simulator.md.
#pragma once

#include <array>
#include <cstdint>

namespace plies::sim {

// ---- sensor geometry (mm) ---------------------------------------------------
inline constexpr double kChipPitchMm = 5.0;        // center-to-outer chip distance
inline constexpr double kSkinThicknessMm = 2.5;    // magnetised elastomer layer
inline constexpr double kChipGapMm = 0.8;          // chip sensing point to skin underside
inline constexpr int kGridN = 13;                  // skin discretised into kGridN^2 cells (= dipoles)
inline constexpr double kSkinHalfWidthMm = 8.0;    // skin covers [-8, 8]^2 mm
// Chip order: center, top (+y, distal), right (+x), bottom (-y), left (-x).
inline constexpr std::array<std::array<double, 2>, 5> kChipXY = {
    {{0.0, 0.0}, {0.0, kChipPitchMm}, {kChipPitchMm, 0.0}, {0.0, -kChipPitchMm}, {-kChipPitchMm, 0.0}}};

// ---- skin mechanics ---------------------------------------------------------
inline constexpr double kSkinModulusMpa = 0.5;     // effective (confined) compressive modulus
inline constexpr double kSkinMaxStrain = 0.45;     // compression saturates (filled elastomer)
inline constexpr double kSkinCreep = 0.04;         // extra compression by elastomer creep
inline constexpr double kSkinCreepTauS = 0.5;
inline constexpr double kSkinSpreadFrac = 0.45;    // load-spreading Gaussian sigma / skin thickness

// ---- magnetics ---------------------------------------------------------------
inline constexpr double kDipoleMoment = 24000.0;   // uT mm^3 per cell (calibrated: contact dB)
inline constexpr double kTempCoeffPerK = -0.0012;  // NdFeB remanence temperature coefficient
inline constexpr double kOffsetTempUtPerK = 1.5;   // chip offset drift
inline constexpr double kNoiseXyUt = 2.5;          // white noise sd, x and y axes
inline constexpr double kNoiseZUt = 4.0;           // white noise sd, z axis
inline constexpr double kRandomWalkUt = 0.08;      // drift random-walk step sd per reading (400 Hz)
inline constexpr double kSessionDriftUt = 8.0;     // amplitude of each slow drift component
inline constexpr double kSpikeProb = 5e-5;         // per reading and chip
inline constexpr double kEarthFieldUt = 50.0;
inline constexpr double kEarthInclinationDeg = 60.0;
inline constexpr double kStartPitchDeg = 30.0;     // gripper pitch at episode start
inline constexpr double kMotorFieldUt = 8.0;       // gripper motor field at full squeeze (sd per axis)

// ---- grasp geometry and dynamics --------------------------------------------
inline constexpr double kTipRadiusXMm = 20.0;      // opposing fingertip pad curvature across
inline constexpr double kTipRadiusYMm = 8.0;       // ... and along the finger
inline constexpr double kHeightShiftPerMm = 0.25;  // contact centre shift (mm) per mm approach height
inline constexpr double kTiltRadPerMm = 0.006;     // upper-tip tilt per mm approach height
inline constexpr double kContactJitterMm = 0.2;    // sd of the contact centre (finger play)
inline constexpr double kShearPerMmHeight = 0.02;  // static shear / normal force per mm height
inline constexpr double kFoldBaseMm = -7.5;        // fold (edge) position of a thin stack on the skin
inline constexpr double kInsertionPerMm = 2.6;     // a layer's fold retreat (mm) per mm of stack above 8 mm, x U(0, 2)
inline constexpr double kNominalStackMm = 8.0;
inline constexpr double kLoftSd = 0.04;            // per-episode log-sd of the stack's loft
inline constexpr double kGripStiffnessNmm = 1.2;   // compliant finger links
inline constexpr double kGripOverlapMm = 1.5;      // commanded close past tip-to-tip contact
inline constexpr double kGapOpenMm = 20.0;         // open tip gap when the close starts
inline constexpr double kCloseSpeedMmS = 60.0;
inline constexpr double kForceRampS = 0.06;        // force controller set-point ramp
inline constexpr double kNaturalHz = 9.0;          // closing mode of the compliant fingers (bare)
inline constexpr double kBaseDamping = 0.3;        // its damping ratio (bare tip on skin)
inline constexpr double kSettleS = 0.12;           // contact to "closed" (start of the labelled grasp)
inline constexpr double kPullDelayS = 0.1;         // grasp start to the start of the pull
inline constexpr double kStackDragN = 0.6;         // normal load between the pinched layers and the stack
inline constexpr double kKineticFrac = 0.8;        // kinetic / static friction
inline constexpr double kSlipRingHz = 45.0;        // skin ringing after a slip event
inline constexpr double kSlipRingTauS = 0.02;
inline constexpr double kBareShear = 0.12;         // tip-on-tip rub during the close / normal force

// Per-board parameters: the same instance id gives the same board in every
// data set (independent of --seed), so a model trained on one file meets the
// same sensor in another.
struct SensorInstance {
  std::array<std::array<double, 3>, 5> offset_ut;  // chip + board offset per chip and axis
  std::array<std::array<double, 3>, 5> gain;       // per axis
  std::array<std::array<double, 2>, 5> chip_xy;    // actual chip positions (mm)
  std::array<double, 3> motor_ut;                  // motor field direction x magnitude
  double skin_thickness_mm;
  // Per-cell magnetic moment (uT mm^3), [kGridN^2][3]: nonuniform magnetisation.
  std::array<std::array<double, 3>, kGridN * kGridN> moment;
};
SensorInstance make_sensor_instance(int instance);

}  // namespace plies::sim
