// Importers: recordings on disk -> plies::Dataset. Each checks every file,
// line and cell and throws plies::Error naming the file, line and column.
#pragma once

#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies {

// Camera frames beside the readings (`--frames DIR`): one folder of PNG or
// JPEG files per episode, each frame tied to the last reading at or before
// its time (reading i of an episode is at i / rate). Every frame must be
// 8-bit 3-channel colour and every frame of the data set one size.
// File names carry a number after an optional prefix ("0.125.png",
// "frame_0012.jpg"): with fps > 0 it only orders the frames, and frame k is
// at start_s + k / fps; with fps = 0 it is the frame's time in seconds.
// Layouts: import_csv_dir reads DIR/<episode file stem>/, import_reskin_dir
// DIR/<class folder>/<episode folder>/. docs/dataset-format.md, "Importers".
struct FrameImportOptions {
  std::string dir;             // empty: no frames
  double fps = 0;              // > 0: frames in name order at this rate; 0: names are times (s)
  double start_s = 0;          // with fps: time of each episode's first frame
  double sensor_x = -1, sensor_y = -1;  // the sensor's pixel (the crop's centre); < 0: the frame's centre
  int crop = -1;               // side of the crop around the sensor; < 0: 3/4 of the frame height (360 at 480)
};

// The original ReSkin layout of the reference work:
//   DIR/<class folder>/<episode folder>/reskin_data_cmd.csv
// no header; 15 magnetometer columns (m0_x .. m4_z), then the label
// (layers + 1; 0 marks a reading outside the labelled grasp), then one more
// column (ignored). The class of an episode comes from its label column.
struct ReskinDirOptions {
  double rate_hz = 400.0;
  std::string file_name = "reskin_data_cmd.csv";
  FrameImportOptions frames;
  std::vector<std::string>* files_read = nullptr;  // if set, receives every file read (the CLI's overwrite check)
};
Dataset import_reskin_dir(const std::string& dir, const ReskinDirOptions& opt = {});

// One CSV per episode with a header row, plus a labels file mapping file name
// to label. Labels may be integers or strings; classes are the distinct
// labels in sorted order (numeric order for integers) unless `classes` fixes
// them. Other columns of the labels file become per-episode metadata.
struct CsvDirOptions {
  std::string labels_file;               // required
  std::string label_column;              // required: column of labels_file
  std::string file_column = "file";      // column of labels_file naming the episode file
  std::vector<std::string> channel_patterns;  // glob patterns over header names; empty = all
  std::vector<std::string> exclude_patterns;  // glob patterns over DIR's file names that are not episodes
  std::vector<std::string> classes;      // explicit class names in order; a label outside is an error
  std::string time_column;               // header column stored as /timestamps (seconds), not a channel; "" = none
  std::string labelled_column;           // header column of 0/1: 1 = a reading of the labelled grasp, 0 = unlabelled; "" = all labelled
  double rate_hz = 100.0;
  FrameImportOptions frames;
  std::vector<std::string>* files_read = nullptr;  // if set, receives every file read (the CLI's overwrite check)
};
Dataset import_csv_dir(const std::string& dir, const CsvDirOptions& opt);

}  // namespace plies
