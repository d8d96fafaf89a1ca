// HDF5 C API rather than the C++ wrapper: explicit about every type and
// layout, and error handling stays ours (the library's own error printing is
// switched off and each failure becomes one plies::Error line).
#include "src/hdf5_store.hpp"

#include <hdf5.h>
#include <sys/mman.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <memory>
#include <type_traits>
#include <vector>

#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/input_file.hpp"

namespace plies {
namespace {

// RAII for an hid_t with its close function.
class Handle {
 public:
  Handle(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Handle() {
    if (id_ >= 0) close_(id_);
  }
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  operator hid_t() const { return id_; }
  bool ok() const { return id_ >= 0; }

 private:
  hid_t id_;
  herr_t (*close_)(hid_t);
};

// Fresh memory costs a page fault per 4 KiB page on first touch, and on
// these VMs that fault, not the copy, dominates reading a big array (60 MB
// of readings: ~160 ms of faults, ~4 ms of copying). Asking for transparent
// huge pages before the first touch cuts the faults 512-fold. Harmless
// where THP is off: the advice is ignored.
template <class T>
void reserve_huge(std::vector<T>& v, std::size_t n) {
  v.reserve(n);
  constexpr uintptr_t kHuge = uintptr_t(2) << 20;
  const auto begin = (reinterpret_cast<uintptr_t>(v.data()) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<uintptr_t>(v.data() + n)) & ~(kHuge - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

void silence_hdf5() {
  static const bool once = [] {
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
    return true;
  }();
  (void)once;
}

// ---------------------------------------------------------------- writing

class Writer {
 public:
  Writer(hid_t file, const std::string& path) : file_(file), path_(path) {}

  template <class T>
  void array(hid_t where, const char* name, hid_t type, const T* data, std::vector<hsize_t> dims) {
    Handle space(H5Screate_simple(int(dims.size()), dims.data(), nullptr), H5Sclose);
    // Fletcher32 on every numeric array (issue 20): HDF5 checks it on each
    // read, so a flipped bit is an error, not a silently different reading.
    // It needs chunks: about 1 MiB of rows each (HDF5's default chunk cache).
    Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    hsize_t rows = 1;
    for (std::size_t i = 1; i < dims.size(); ++i) rows *= dims[i];
    std::vector<hsize_t> chunk = dims;
    chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], (hsize_t(1) << 20) / (sizeof(T) * std::max<hsize_t>(rows, 1))));
    if (dims[0] > 0 && (H5Pset_chunk(dcpl, int(chunk.size()), chunk.data()) < 0 || H5Pset_fletcher32(dcpl) < 0)) fail(name);
    Handle set(H5Dcreate2(where, name, type, space, H5P_DEFAULT, dims[0] > 0 ? hid_t(dcpl) : H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
    if (!set.ok() || H5Dwrite(set, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) fail(name);
  }

  void strings(hid_t where, const char* name, const std::vector<std::string>& v, bool attribute) {
    Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    std::vector<const char*> ptrs;
    for (const auto& s : v) ptrs.push_back(s.c_str());
    const hsize_t n = v.size();
    Handle space(H5Screate_simple(1, &n, nullptr), H5Sclose);
    if (attribute) {
      Handle a(H5Acreate2(where, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
      if (!a.ok() || H5Awrite(a, type, ptrs.data()) < 0) fail(name);
    } else {
      Handle d(H5Dcreate2(where, name, type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
      if (!d.ok() || H5Dwrite(d, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.data()) < 0) fail(name);
    }
  }

  void string_attr(const char* name, const std::string& s) {
    Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
    H5Tset_size(type, H5T_VARIABLE);
    H5Tset_cset(type, H5T_CSET_UTF8);
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle a(H5Acreate2(file_, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    const char* p = s.c_str();
    if (!a.ok() || H5Awrite(a, type, &p) < 0) fail(name);
  }

  template <class T>
  void scalar_attr(const char* name, hid_t type, T value, hid_t on = -1) {
    Handle space(H5Screate(H5S_SCALAR), H5Sclose);
    Handle a(H5Acreate2(on >= 0 ? on : file_, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    if (!a.ok() || H5Awrite(a, type, &value) < 0) fail(name);
  }

  [[noreturn]] void fail(const char* what) { throw Error(path_ + ": cannot write '" + what + "'"); }

 private:
  hid_t file_;
  const std::string& path_;
};

// ---------------------------------------------------------------- reading

class Reader {
 public:
  Reader(hid_t file, const std::string& path, uint64_t file_bytes) : file_(file), path_(path), file_bytes_(file_bytes) {}

  // A damaged dataspace can claim 2^60 values: refuse what the file cannot
  // hold before allocating for it (found by fuzz_hdf5). Deflate packs at
  // most about 1,000:1, so compressed data gets that much room.
  void check_fits(const char* name, hid_t set, hsize_t count, std::size_t bytes_each) const {
    bool compressed = false;
    if (set >= 0) {
      Handle dcpl(H5Dget_create_plist(set), H5Pclose);
      const int nf = dcpl.ok() ? H5Pget_nfilters(dcpl) : 0;
      for (int i = 0; i < nf; ++i) {
        unsigned flags = 0;
        std::size_t nv = 0;
        compressed |= H5Pget_filter2(dcpl, unsigned(i), &flags, &nv, nullptr, 0, nullptr, nullptr) != H5Z_FILTER_FLETCHER32;
      }
    }
    const long double need = (long double)count * (long double)bytes_each;
    const long double room = (long double)file_bytes_ * (compressed ? 1100.0L : 1.0L) + (compressed ? 1e6L : 0.0L);
    if (need > room)
      throw Error(path_ + ": '" + name + "' claims " + std::to_string(count) + " values, more than the file's " +
                  std::to_string(file_bytes_) + " bytes can hold (damaged file?)");
  }

  bool has(const char* name) const { return H5Lexists(file_, name, H5P_DEFAULT) > 0; }

  // After a failed read: did HDF5's Fletcher32 filter report a mismatch?
  static bool checksum_failed() {
    bool found = false;
    H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD,
             [](unsigned, const H5E_error2_t* e, void* found) -> herr_t {
               if (e->desc && ::strcasestr(e->desc, "fletcher32")) *static_cast<bool*>(found) = true;
               return 0;
             },
             &found);
    return found;
  }

  // Reads a numeric array, converting to T's native type; checks the rank.
  template <class T>
  std::vector<T> array(const char* name, hid_t mem_type, int rank, std::vector<hsize_t>* dims_out = nullptr) {
    Handle set(H5Dopen2(file_, name, H5P_DEFAULT), H5Dclose);
    if (!set.ok()) throw Error(path_ + ": missing dataset '" + name + "' (is this a plies dataset?)");
    Handle space(H5Dget_space(set), H5Sclose);
    const int r = H5Sget_simple_extent_ndims(space);
    if (r != rank)
      throw Error(path_ + ": '" + name + "' has rank " + std::to_string(r) + ", expected " + std::to_string(rank));
    // HDF5 converts on read, truncating 0.5 offsets to 0 or turning text into
    // garbage: only integers become integers, only numbers become floats.
    // h5py stores numpy bools as an enum over int8: integers too.
    Handle type(H5Dget_type(set), H5Tclose);
    H5T_class_t stored = H5Tget_class(type);
    if (stored == H5T_ENUM) {
      Handle base(H5Tget_super(type), H5Tclose);
      if (H5Tget_class(base) == H5T_INTEGER) stored = H5T_INTEGER;
    }
    const bool want_int = std::is_integral_v<T>;
    if (!(stored == H5T_INTEGER || stored == H5T_BITFIELD || (!want_int && stored == H5T_FLOAT)))
      throw Error(path_ + ": '" + name + "' is stored as " +
                  (stored == H5T_FLOAT ? "floating point" : stored == H5T_STRING ? "text" : "a non-numeric type") +
                  ", expected " + (want_int ? "integers" : "numbers"));
    std::vector<hsize_t> dims(static_cast<std::size_t>(rank), 0);
    H5Sget_simple_extent_dims(space, dims.data(), nullptr);
    const hssize_t points = H5Sget_simple_extent_npoints(space);
    if (points < 0) throw Error(path_ + ": cannot read the shape of '" + name + "' (damaged file?)");
    const hsize_t total = hsize_t(points);
    check_fits(name, set, total, std::max<std::size_t>(1, H5Tget_size(type)));
    std::vector<T> out;
    reserve_huge(out, total);
    out.resize(total);
    if (total && H5Dread(set, mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) {
      if (checksum_failed())
        throw Error(path_ + ": damaged dataset file: '" + name + "' fails its Fletcher32 checksum (changed on disk or "
                    "in a copy); copy it again or re-import it");
      throw Error(path_ + ": cannot read '" + name + "' (truncated or damaged file?)");
    }
    if (dims_out) *dims_out = dims;
    return out;
  }

  std::vector<std::string> strings(hid_t obj, const char* name, bool attribute) {
    Handle h(attribute ? H5Aopen(obj, name, H5P_DEFAULT) : H5Dopen2(obj, name, H5P_DEFAULT),
             attribute ? H5Aclose : H5Dclose);
    if (!h.ok()) throw Error(path_ + ": missing " + (attribute ? "attribute '" : "dataset '") + name + "'");
    Handle ftype(attribute ? H5Aget_type(h) : H5Dget_type(h), H5Tclose);
    if (H5Tget_class(ftype) != H5T_STRING)
      throw Error(path_ + ": '" + name + "' holds " + "non-string data, expected strings");
    Handle space(attribute ? H5Aget_space(h) : H5Dget_space(h), H5Sclose);
    const hssize_t n = H5Sget_simple_extent_npoints(space);
    if (n < 0) throw Error(path_ + ": cannot read the shape of '" + name + "' (damaged file?)");
    check_fits(name, attribute ? hid_t(-1) : hid_t(h), hsize_t(n),
               H5Tis_variable_str(ftype) > 0 ? 1 : std::max<std::size_t>(1, H5Tget_size(ftype)));
    std::vector<std::string> out;
    if (H5Tis_variable_str(ftype) > 0) {
      Handle mtype(H5Tcopy(H5T_C_S1), H5Tclose);
      H5Tset_size(mtype, H5T_VARIABLE);
      H5Tset_cset(mtype, H5Tget_cset(ftype));
      std::vector<char*> ptrs(std::size_t(n), nullptr);
      const herr_t rc = attribute ? H5Aread(h, mtype, ptrs.data())
                                  : H5Dread(h, mtype, H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.data());
      if (rc < 0) throw Error(path_ + ": cannot read strings '" + name + "'");
      for (char* p : ptrs) out.emplace_back(p ? p : "");
      H5Dvlen_reclaim(mtype, space, H5P_DEFAULT, ptrs.data());
    } else {  // fixed-length strings, as some tools write them
      const std::size_t len = H5Tget_size(ftype);
      std::vector<char> buf(std::size_t(n) * len);
      const herr_t rc = attribute ? H5Aread(h, ftype, buf.data())
                                  : H5Dread(h, ftype, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf.data());
      if (rc < 0) throw Error(path_ + ": cannot read strings '" + name + "'");
      for (hssize_t i = 0; i < n; ++i) {
        const char* p = buf.data() + std::size_t(i) * len;
        out.emplace_back(p, strnlen(p, len));
      }
    }
    return out;
  }

  bool has_attr(const char* name) const { return H5Aexists(file_, name) > 0; }

  template <class T>
  T scalar_attr(const char* name, hid_t mem_type, hid_t on = -1, const char* on_name = nullptr) {
    Handle a(H5Aopen(on >= 0 ? on : file_, name, H5P_DEFAULT), H5Aclose);
    if (!a.ok())
      throw Error(path_ + ": missing attribute '" + (on_name ? std::string(on_name) + "/" : std::string()) + name +
                  "' (is this a plies dataset?)");
    Handle space(H5Aget_space(a), H5Sclose);
    if (H5Sget_simple_extent_npoints(space) != 1)
      throw Error(path_ + ": attribute '" + (on_name ? std::string(on_name) + "/" : std::string()) + name +
                  "' must hold one value");
    T v{};
    if (H5Aread(a, mem_type, &v) < 0) throw Error(path_ + ": cannot read attribute '" + name + "'");
    return v;
  }

 private:
  hid_t file_;
  const std::string& path_;
  uint64_t file_bytes_;
};

}  // namespace

void write_dataset(const Dataset& ds, const std::string& path) {
  silence_hdf5();
  ds.validate(path);
  AtomicOutput out(path);
  {
    // The 1.8 file format (2008; h5py and every HDF5 since read it) stores
    // an attribute past 64 KiB densely: the names of ~4,000+ channels are
    // one. Not "latest": a file must stay readable by older HDF5 releases.
    Handle fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
    H5Pset_libver_bounds(fapl, H5F_LIBVER_V18, H5F_LIBVER_V18);
    Handle file(H5Fcreate(out.temp_path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl), H5Fclose);
    if (!file.ok()) throw Error(path + ": cannot create file");
    Writer w(file, path);
    const hsize_t N = ds.num_readings(), C = ds.num_channels(), E = ds.num_episodes();
    // Uncompressed, in 1 MiB chunks with Fletcher32 (Writer::array): the
    // checksum costs a few ms per 60 MB read (docs/robustness.md).
    w.array(file, "readings", H5T_NATIVE_FLOAT, ds.readings.data(), {N, C});
    w.array(file, "episode_offsets", H5T_NATIVE_INT64, ds.episode_offsets.data(), {E + 1});
    w.array(file, "labels", H5T_NATIVE_INT32, ds.labels.data(), {E});
    if (!ds.timestamps.empty()) w.array(file, "timestamps", H5T_NATIVE_DOUBLE, ds.timestamps.data(), {N});
    if (!ds.reading_labels.empty())
      w.array(file, "reading_labels", H5T_NATIVE_INT32, ds.reading_labels.data(), {N});
    if (!ds.groups.empty()) w.array(file, "groups", H5T_NATIVE_INT64, ds.groups.data(), {E});
    if (!ds.episode_meta.empty()) {
      Handle g(H5Gcreate2(file, "episodes", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      if (!g.ok()) w.fail("episodes");
      for (const auto& m : ds.episode_meta) {
        if (m.is_numeric)
          w.array(g, m.name.c_str(), H5T_NATIVE_DOUBLE, m.numbers.data(), {E});
        else
          w.strings(g, m.name.c_str(), m.texts, false);
      }
    }
    if (!ds.frames.empty()) {
      // Camera frames (docs/dataset-format.md, "/frames"): the image files
      // as they came, concatenated, with offsets; old readers skip the group.
      const Frames& fr = ds.frames;
      Handle g(H5Gcreate2(file, "frames", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      if (!g.ok()) w.fail("frames");
      const hsize_t F = fr.size();
      w.array(g, "encoded", H5T_NATIVE_UINT8, fr.encoded.data(), {hsize_t(fr.encoded.size())});
      w.array(g, "byte_offsets", H5T_NATIVE_INT64, fr.byte_offsets.data(), {F + 1});
      w.array(g, "episode_offsets", H5T_NATIVE_INT64, fr.episode_offsets.data(), {E + 1});
      w.array(g, "reading", H5T_NATIVE_INT64, fr.reading.data(), {F});
      w.array(g, "timestamps", H5T_NATIVE_DOUBLE, fr.timestamps.data(), {F});
      w.scalar_attr("width", H5T_NATIVE_INT, fr.width, g);
      w.scalar_attr("height", H5T_NATIVE_INT, fr.height, g);
      w.scalar_attr("fps", H5T_NATIVE_DOUBLE, fr.fps, g);
      w.scalar_attr("sensor_x", H5T_NATIVE_DOUBLE, fr.sensor_x, g);
      w.scalar_attr("sensor_y", H5T_NATIVE_DOUBLE, fr.sensor_y, g);
      w.scalar_attr("crop", H5T_NATIVE_INT, fr.crop, g);
    }
    w.strings(file, "classes", ds.classes, true);
    w.strings(file, "channels", ds.channels, true);
    w.scalar_attr("rate_hz", H5T_NATIVE_DOUBLE, ds.rate_hz);
    w.string_attr("format", kDatasetFormat);
    w.scalar_attr("format_version", H5T_NATIVE_INT, kDatasetFormatVersion);
    w.string_attr("source", ds.source);
    if (H5Fflush(file, H5F_SCOPE_GLOBAL) < 0) throw Error(path + ": cannot flush");
  }
  out.commit();
}

Dataset read_dataset(const std::string& path) {
  silence_hdf5();
  std::error_code ec;
  require_regular_file(path, "a dataset file");
  if (H5Fis_hdf5(path.c_str()) <= 0) throw Error(path + ": not an HDF5 file");
  Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!file.ok()) throw Error(path + ": cannot open HDF5 file (truncated or damaged?)");
  Reader r(file, path, std::filesystem::file_size(path, ec));
  Dataset ds;
  // Both are optional (a file written by hand may carry neither), but when
  // present they must say plies: another tool's HDF5 with arrays of the same
  // names would otherwise be read as readings.
  if (r.has_attr("format")) {
    const std::vector<std::string> f = r.strings(file, "format", true);
    if (f.size() != 1 || f[0] != kDatasetFormat)
      throw Error(path + ": its 'format' attribute is '" + (f.empty() ? std::string() : f[0]) + "', expected '" +
                  kDatasetFormat + "': not a plies dataset");
  }
  if (r.has_attr("format_version")) {
    const int v = r.scalar_attr<int>("format_version", H5T_NATIVE_INT);
    if (v < 1) throw Error(path + ": dataset format version " + std::to_string(v) + " (expected 1 or more): damaged");
    if (v > kDatasetFormatVersion)
      throw Error(path + ": dataset format version " + std::to_string(v) + " is newer than this plies reads (" +
                  std::to_string(kDatasetFormatVersion) + "); upgrade plies");
  }
  ds.classes = r.strings(file, "classes", true);
  ds.channels = r.strings(file, "channels", true);
  ds.rate_hz = r.scalar_attr<double>("rate_hz", H5T_NATIVE_DOUBLE);
  if (r.has_attr("source")) {
    auto s = r.strings(file, "source", true);
    if (!s.empty()) ds.source = s[0];
  }
  std::vector<hsize_t> dims;
  ds.readings = r.array<float>("readings", H5T_NATIVE_FLOAT, 2, &dims);
  if (dims[1] != ds.channels.size())
    throw Error(path + ": readings have " + std::to_string(dims[1]) + " columns but " +
                std::to_string(ds.channels.size()) + " channel names");
  ds.episode_offsets = r.array<int64_t>("episode_offsets", H5T_NATIVE_INT64, 1);
  ds.labels = r.array<int32_t>("labels", H5T_NATIVE_INT32, 1);
  if (r.has("timestamps")) ds.timestamps = r.array<double>("timestamps", H5T_NATIVE_DOUBLE, 1);
  if (r.has("reading_labels")) ds.reading_labels = r.array<int32_t>("reading_labels", H5T_NATIVE_INT32, 1);
  if (r.has("groups")) ds.groups = r.array<int64_t>("groups", H5T_NATIVE_INT64, 1);
  if (r.has("episodes")) {
    Handle g(H5Gopen2(file, "episodes", H5P_DEFAULT), H5Gclose);
    hsize_t n = 0;
    H5Gget_num_objs(g, &n);
    for (hsize_t i = 0; i < n; ++i) {
      char name[256];
      H5Gget_objname_by_idx(g, i, name, sizeof name);
      Handle set(H5Dopen2(g, name, H5P_DEFAULT), H5Dclose);
      Handle type(H5Dget_type(set), H5Tclose);
      MetaColumn m;
      m.name = name;
      if (H5Tget_class(type) == H5T_STRING) {
        m.texts = r.strings(g, name, false);
      } else {
        m.is_numeric = true;
        const std::string full = std::string("episodes/") + name;
        m.numbers = r.array<double>(full.c_str(), H5T_NATIVE_DOUBLE, 1);
      }
      ds.episode_meta.push_back(std::move(m));
    }
  }
  if (r.has("frames")) {
    Handle g(H5Gopen2(file, "frames", H5P_DEFAULT), H5Gclose);
    if (!g.ok()) throw Error(path + ": '/frames' is not a group (damaged file?)");
    Frames& fr = ds.frames;
    fr.encoded = r.array<uint8_t>("frames/encoded", H5T_NATIVE_UINT8, 1);
    fr.byte_offsets = r.array<int64_t>("frames/byte_offsets", H5T_NATIVE_INT64, 1);
    fr.episode_offsets = r.array<int64_t>("frames/episode_offsets", H5T_NATIVE_INT64, 1);
    fr.reading = r.array<int64_t>("frames/reading", H5T_NATIVE_INT64, 1);
    fr.timestamps = r.array<double>("frames/timestamps", H5T_NATIVE_DOUBLE, 1);
    fr.width = r.scalar_attr<int>("width", H5T_NATIVE_INT, g, "frames");
    fr.height = r.scalar_attr<int>("height", H5T_NATIVE_INT, g, "frames");
    fr.fps = r.scalar_attr<double>("fps", H5T_NATIVE_DOUBLE, g, "frames");
    fr.sensor_x = r.scalar_attr<double>("sensor_x", H5T_NATIVE_DOUBLE, g, "frames");
    fr.sensor_y = r.scalar_attr<double>("sensor_y", H5T_NATIVE_DOUBLE, g, "frames");
    fr.crop = r.scalar_attr<int>("crop", H5T_NATIVE_INT, g, "frames");
  }
  ds.validate(path);
  ds.file = path;
  return ds;
}

}  // namespace plies
