// The CSV importers, as `plies import` runs them. The first byte picks the
// importer; the rest is split at the first "\n---\n" (or the end):
//   reskin-dir: DIR/<class>/<episode>/reskin_data_cmd.csv = part 1, and a
//               second episode = part 2 (if any);
//   csv:        DIR/labels.csv = part 1, DIR/a.csv = part 2, with a label
//               column, a channel pattern and optional classes from byte 0.
#include <filesystem>
#include <string>
#include <string_view>

#include "datasets/importers.hpp"
#include "fuzz/fuzz_util.hpp"

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace plies;
  if (size < 1) return 0;
  const uint8_t mode = data[0];
  const std::string_view all(reinterpret_cast<const char*>(data + 1), size - 1);
  const auto cut = all.find("\n---\n");
  const std::string_view a = all.substr(0, cut);
  const std::string_view b = cut == std::string_view::npos ? std::string_view() : all.substr(cut + 5);
  const fs::path dir = fuzz::work_dir() / "import";
  std::error_code ec;
  fs::remove_all(dir, ec);
  auto put = [](const fs::path& p, std::string_view s) {
    fs::create_directories(p.parent_path());
    fuzz::write_file(p, reinterpret_cast<const uint8_t*>(s.data()), s.size());
  };
  if (mode & 1) {
    put(dir / "1 layer" / "ep0" / "reskin_data_cmd.csv", a);
    if (!b.empty()) put(dir / "2 layers" / "ep1" / "reskin_data_cmd.csv", b);
    fuzz::expect_plies_error([&] { import_reskin_dir(dir.string()); });
  } else {
    put(dir / "labels.csv", a);
    put(dir / "a.csv", b);
    CsvDirOptions o;
    o.labels_file = (dir / "labels.csv").string();
    o.label_column = (mode & 2) ? "label" : "slip";
    if (mode & 4) o.channel_patterns = {"m*"};
    if (mode & 8) o.classes = {"0", "1"};
    if (mode & 16) o.file_column = "name";
    fuzz::expect_plies_error([&] { import_csv_dir(dir.string(), o); });
  }
  return 0;
}
