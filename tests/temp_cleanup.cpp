// Linked into every test binary (cmake/PliesHelpers.cmake, plies_add_test):
// when the process exits, removes what its tests made under the temp
// directory. The helpers name those plies_<what>_<pid> (tests/test_util.hpp,
// tests/cli/cli_test_util.hpp, ...), so ctest's many processes never share
// one; without this each run left them behind (4.3 GB after a few weeks of
// runs here). A process killed before its exit leaves its own, as before.
#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>

namespace {

bool made_by(const std::string& name, const std::string& pid) {
  if (name.rfind("plies_", 0) != 0) return false;
  const std::string tag = "_" + pid;
  const auto at = name.rfind(tag);
  if (at == std::string::npos) return false;
  const auto end = at + tag.size();
  return end == name.size() || name[end] == '.';  // plies_x_<pid> or plies_x_<pid>.h5
}

struct RemoveThisProcessesTempFiles {
  ~RemoveThisProcessesTempFiles() {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path tmp = fs::temp_directory_path(ec);
    if (ec) return;
    const std::string pid = std::to_string(::getpid());
    for (fs::directory_iterator it(tmp, ec), end; !ec && it != end; it.increment(ec))
      if (made_by(it->path().filename().string(), pid)) {
        std::error_code rm;
        fs::remove_all(it->path(), rm);  // best effort: never throw at exit
      }
  }
} remove_at_exit;

}  // namespace
