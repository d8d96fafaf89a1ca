// The simulated webcam: the frames a camera about 30 cm beside the gripper
// takes of one simulated grasp, rendered with OpenCV from the simulator's own
// geometry (EpisodeGeometry: tip gap, the layers between the pads, the swept
// top fold, the edge depth, the stack below, the lift). Model, constants and
// figures: docs/simulator.md, "The camera".
//
//   plies::CameraOptions cam;  cam.width = 160;           // everything scales: crop 90, sensor (80, 60)
//   plies::EpisodeSignal s = plies::simulate_grasp(cfg, g, rng);
//   plies::RenderedFrames fr = plies::render_grasp_frames(cfg, g, s, s.grasp_begin, s.grasp_end, cam, seed);
//   // fr.images[f] (BGR), fr.encoded[f] (JPEG bytes), fr.reading[f], fr.timestamps[f]
//
// The camera is a sensor, not a label oracle: a frame shows the rendered
// geometry and nothing else of the grasp (no label, no class-dependent
// colour or placement). At webcam resolution a compressed layer is a few
// pixels, so two thin layers and three can be hard to tell apart.
//
// Letters: F frames of one grasp.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "datasets/frames.hpp"
#include "datasets/simulator.hpp"

namespace plies {

// CameraOptions (width, fps, vary, keep_images; height(), crop(),
// sensor_x(), sensor_y(), frame_rate()) and check_camera_options() are
// declared in datasets/simulator.hpp, so that SimOptions can hold them.

struct RenderedFrames {
  std::vector<Image> images;                  // [F] decoded BGR, width x height (empty unless cam.keep_images)
  std::vector<std::vector<uint8_t>> encoded;  // [F] the same frames as the webcam sends them (JPEG, per-episode quality)
  std::vector<std::size_t> reading;           // [F] reading index within the episode
  std::vector<double> timestamps;             // [F] s since the episode start
  int jpeg_quality = 0;                       // this episode's JPEG quality
  std::size_t size() const { return reading.size(); }
};

// The frames a webcam takes of readings [begin, end) of the simulated grasp
// `s` of spec `g` (s = simulate_grasp(cfg, g, ...)). Frames come every
// 1 / cam.frame_rate(g.rate_hz) s from a seeded phase within the first
// period (the webcam is not synchronised with the skin); each shows the
// geometry of, and is tied to, the last reading at or before its time. At
// least one frame when begin < end. Deterministic in (everything, seed);
// the per-episode nuisances (lighting, exposure, white balance, pose, blur,
// noise, JPEG quality) are drawn from `seed` when cam.vary.
// plies::UsageError for bad options or a range outside the episode.
RenderedFrames render_grasp_frames(const SimConfig& cfg, const GraspSpec& g, const EpisodeSignal& s, std::size_t begin,
                                   std::size_t end, const CameraOptions& cam, uint64_t seed);

}  // namespace plies
