// Importers: recordings on disk -> plies::Dataset. Each checks every file,
// line and cell and throws plies::Error naming the file, line and column.
#pragma once

#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies {

// The original ReSkin layout of the reference work:
//   DIR/<class folder>/<episode folder>/reskin_data_cmd.csv
// no header; 15 magnetometer columns (m0_x .. m4_z), then the label
// (layers + 1; 0 marks a reading outside the labelled grasp), then one more
// column (ignored). The class of an episode comes from its label column.
struct ReskinDirOptions {
  double rate_hz = 400.0;
  std::string file_name = "reskin_data_cmd.csv";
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
  std::vector<std::string> classes;      // explicit class names in order; a label outside is an error
  double rate_hz = 100.0;
  std::vector<std::string>* files_read = nullptr;  // if set, receives every file read (the CLI's overwrite check)
};
Dataset import_csv_dir(const std::string& dir, const CsvDirOptions& opt);

}  // namespace plies
