// The HDF5 dataset store: round trip, atomic writes, rejection of bad files.
#include <gtest/gtest.h>
#include <hdf5.h>
#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "tests/test_util.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

fs::path temp_dir() {
  auto d = fs::temp_directory_path() / ("plies_test_store_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

Dataset small_dataset(std::size_t channels, std::size_t classes) {
  Dataset ds;
  for (std::size_t c = 0; c < channels; ++c) ds.channels.push_back("ch" + std::to_string(c));
  for (std::size_t k = 0; k < classes; ++k) ds.classes.push_back("class " + std::to_string(k));
  ds.rate_hz = 400;
  ds.source = "test";
  std::vector<float> rows;
  for (int e = 0; e < 5; ++e) {
    const std::size_t n = 3 + std::size_t(e);
    rows.resize(n * channels);
    for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = float(e * 1000 + int(i)) * 0.5f;
    ds.add_episode(rows.data(), n, int32_t(std::size_t(e) % classes));
  }
  ds.episode_meta.push_back({"cloth", false, {}, {"gray", "white", "gray", "x", "y"}});
  ds.episode_meta.push_back({"height_mm", true, {0.5, -1.0, 2.0, 0.0, 1.25}, {}});
  return ds;
}

}  // namespace

class StoreTest : public ::testing::TestWithParam<std::pair<int, int>> {};

TEST_P(StoreTest, RoundTripKeepsEverything) {
  const auto [C, K] = GetParam();
  Dataset ds = small_dataset(std::size_t(C), std::size_t(K));
  ds.groups = {0, 0, 1, 1, 2};
  ds.timestamps.resize(ds.num_readings());
  for (std::size_t i = 0; i < ds.timestamps.size(); ++i) ds.timestamps[i] = double(i) / 400.0;
  ds.reading_labels.assign(ds.num_readings(), kUnlabelled);
  ds.reading_labels[4] = 1 % K;
  const auto path = (temp_dir() / "rt.h5").string();
  write_dataset(ds, path);
  const Dataset back = read_dataset(path);
  EXPECT_EQ(back.channels, ds.channels);
  EXPECT_EQ(back.classes, ds.classes);
  EXPECT_EQ(back.rate_hz, ds.rate_hz);
  EXPECT_EQ(back.source, ds.source);
  EXPECT_EQ(back.readings, ds.readings);
  EXPECT_EQ(back.episode_offsets, ds.episode_offsets);
  EXPECT_EQ(back.labels, ds.labels);
  EXPECT_EQ(back.groups, ds.groups);
  EXPECT_EQ(back.timestamps, ds.timestamps);
  EXPECT_EQ(back.reading_labels, ds.reading_labels);
  ASSERT_EQ(back.episode_meta.size(), 2u);
  ASSERT_NE(back.meta("cloth"), nullptr);
  EXPECT_EQ(back.meta("cloth")->texts, ds.episode_meta[0].texts);
  ASSERT_NE(back.meta("height_mm"), nullptr);
  EXPECT_EQ(back.meta("height_mm")->numbers, ds.episode_meta[1].numbers);
}

// The same code serves 15-channel ReSkin, 30-channel two-board and 3..9-channel sets.
INSTANTIATE_TEST_SUITE_P(ChannelsAndClasses, StoreTest,
                         ::testing::Values(std::pair{15, 4}, std::pair{30, 2}, std::pair{3, 3}, std::pair{9, 5}));

TEST(Store, FailedWriteLeavesExistingFileIntact) {
  const auto path = (temp_dir() / "keep.h5").string();
  Dataset good = small_dataset(15, 4);
  write_dataset(good, path);
  Dataset bad = small_dataset(15, 4);
  bad.readings[7] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_THROW(write_dataset(bad, path), Error);
  EXPECT_EQ(read_dataset(path).readings, good.readings);
  for (const auto& e : fs::directory_iterator(fs::path(path).parent_path()))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

TEST(Store, InvalidDatasetIsNotWritten) {
  const auto path = (temp_dir() / "never.h5").string();
  fs::remove(path);
  Dataset ds = small_dataset(3, 2);
  ds.labels[1] = 7;  // out of range
  EXPECT_THROW(write_dataset(ds, path), Error);
  EXPECT_FALSE(fs::exists(path));
}

TEST(Store, NamesMustBeUniqueAndTimestampsFinite) {
  const auto expect_refused = [](const Dataset& ds, const std::string& what) {
    try {
      ds.validate("d.h5");
      FAIL() << "accepted: " << what;
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()), what);
    }
  };
  Dataset ds = small_dataset(3, 2);
  ds.classes[1] = ds.classes[0];
  expect_refused(ds, "d.h5: class 0 and class 1 are both named 'class 0'; names must be unique");
  ds = small_dataset(3, 2);
  ds.channels[2] = "";
  expect_refused(ds, "d.h5: channel 2 has an empty name");
  ds = small_dataset(3, 2);
  ds.timestamps.assign(ds.num_readings(), 0.0);
  ds.timestamps[4] = std::nan("");
  expect_refused(ds, "d.h5: timestamp 4 is not finite (expected seconds since the episode's start)");
  ds.timestamps.assign(ds.num_readings(), 0.0);
  ds.timestamps[1] = 0.5;  // episode 0 holds readings 0..2
  expect_refused(ds, "d.h5: timestamp 2 (0 s) is before the one before it (0.5 s) in episode 0; time must not run "
                     "backwards within an episode");
  ds.timestamps[1] = 0.0;
  ds.timestamps[2] = 7.0;  // the last of episode 0; episode 1 starts its own clock at 0
  EXPECT_NO_THROW(ds.validate("d.h5"));
  ds = small_dataset(3, 2);
  ds.episode_meta[1].name = "cloth";
  expect_refused(ds, "d.h5: two metadata columns are named 'cloth'");
  ds.episode_meta[1].name = "a/b";
  expect_refused(ds, "d.h5: metadata column 1 is named 'a/b' (a name must be non-empty, not '.', and hold no '/')");
}

// The class check of evaluate, predict and run: the hint to reorder is for
// imported data, the only kind whose classes an option can order.
TEST(Store, ClassNamesOfModelAndDataMustAgree) {
  Dataset ds = small_dataset(3, 2);
  EXPECT_NO_THROW(check_class_names(ds.classes, ds, "m.plies", "d.h5"));
  const std::vector<std::string> other = {"class 1", "class 0"};
  std::string e = test::error_of([&] { check_class_names(other, ds, "m.plies", "d.h5"); });
  EXPECT_EQ(e, "m.plies: trained on 2 classes (class 1, class 0), d.h5 has 2 (class 0, class 1)");
  ds.source = "imported: csv recordings";
  e = test::error_of([&] { check_class_names(other, ds, "m.plies", "d.h5"); });
  EXPECT_EQ(e, "m.plies: trained on 2 classes (class 1, class 0), d.h5 has 2 (class 0, class 1); import the data "
               "with --classes in the model's order");
}

// Outputs are renamed into place: a symlink is written through (the link
// stays), a FIFO or device is refused instead of being replaced.
TEST(Store, OutputsWriteThroughSymlinksAndRefuseFifos) {
  const auto dir = temp_dir();
  const auto real = dir / "real.h5", link = dir / "link.h5", fifo = dir / "fifo.h5";
  fs::remove(real);
  fs::remove(link);
  fs::remove(fifo);
  fs::create_symlink(real, link);
  const Dataset ds = small_dataset(3, 2);
  write_dataset(ds, link.string());
  EXPECT_TRUE(fs::is_symlink(link));
  EXPECT_EQ(read_dataset(real.string()).num_episodes(), ds.num_episodes());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  try {
    write_dataset(ds, fifo.string());
    FAIL() << "a FIFO was written over";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("exists and is not a regular file (a FIFO, socket or device)"),
              std::string::npos)
        << e.what();
  }
  EXPECT_EQ(fs::status(fifo).type(), fs::file_type::fifo);
}

// A name that fits NAME_MAX but not the temporary's longer one is named as
// such, not as a write that failed.
TEST(Store, ANameTooLongForItsTemporaryIsNamed) {
  const auto dir = temp_dir();
  const std::string name = std::string(250, 'x') + ".h5";  // 253 characters
  try {
    write_dataset(small_dataset(3, 2), (dir / name).string());
    FAIL() << "written";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(": a file name of 253 characters leaves no room for the "), std::string::npos) << m;
    EXPECT_NE(m.find(" more of the temporary plies writes first; give a name of at most "), std::string::npos) << m;
  }
  EXPECT_FALSE(fs::exists(dir / name));
}

TEST(Store, RejectsNonHdf5AndTruncatedFiles) {
  const auto dir = temp_dir();
  const auto text = (dir / "text.h5").string();
  std::ofstream(text) << "not hdf5\n";
  try {
    read_dataset(text);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("text.h5: not an HDF5 file"), std::string::npos) << e.what();
  }
  const auto full = (dir / "full.h5").string();
  write_dataset(small_dataset(15, 4), full);
  const auto cut = (dir / "cut.h5").string();
  fs::copy_file(full, cut, fs::copy_options::overwrite_existing);
  fs::resize_file(cut, fs::file_size(full) / 2);
  EXPECT_THROW(read_dataset(cut), Error);
  EXPECT_THROW(read_dataset((dir / "missing.h5").string()), Error);
}

TEST(Store, RejectsHdf5WithoutPliesSchema) {
  const auto path = (temp_dir() / "foreign.h5").string();
  hid_t f = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
  H5Fclose(f);
  try {
    read_dataset(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("foreign.h5"), std::string::npos);
  }
}

// A 64 x 64 taxel skin has 4,096 channels. Their names are an attribute,
// and HDF5's compact attributes stop at 64 KiB (16 bytes per
// variable-length name: about 4,000 of them), so the file stores them densely.
TEST(Store, ThousandsOfChannelNamesFit) {
  const auto path = (temp_dir() / "taxels.h5").string();
  const Dataset ds = small_dataset(5000, 2);
  write_dataset(ds, path);
  const Dataset back = read_dataset(path);
  EXPECT_EQ(back.channels, ds.channels);
  EXPECT_EQ(back.readings, ds.readings);
}

// Another tool's file that happens to hold arrays of plies' names, and
// version numbers a plies never wrote.
TEST(Store, FormatAttributesMustSayPlies) {
  const auto dir = temp_dir();
  const auto set_attr = [](const std::string& path, const char* name, hid_t type, const void* value) {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    H5Adelete(f, name);
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t a = H5Acreate2(f, name, type, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, type, value);
    H5Aclose(a);
    H5Sclose(space);
    H5Fclose(f);
  };
  const auto error_of = [](const std::string& path) { return test::error_of([&] { read_dataset(path); }); };
  const auto other = (dir / "other_tool.h5").string();
  write_dataset(small_dataset(3, 2), other);
  const hid_t vlen = H5Tcopy(H5T_C_S1);
  H5Tset_size(vlen, H5T_VARIABLE);
  const char* name = "mne-raw";
  set_attr(other, "format", vlen, &name);
  H5Tclose(vlen);
  EXPECT_NE(error_of(other).find("other_tool.h5: its 'format' attribute is 'mne-raw', expected 'plies-dataset'"),
            std::string::npos)
      << error_of(other);
  for (const int v : {0, 2}) {
    const auto path = (dir / ("version" + std::to_string(v) + ".h5")).string();
    write_dataset(small_dataset(3, 2), path);
    set_attr(path, "format_version", H5T_NATIVE_INT, &v);
    const std::string want = v == 0 ? "version0.h5: dataset format version 0 (expected 1 or more): damaged"
                                    : "version2.h5: dataset format version 2 is newer than this plies reads (1)";
    EXPECT_NE(error_of(path).find(want), std::string::npos) << error_of(path);
  }
}

// HDF5 would convert on read: 0.5 offsets truncated to 0, text read as bytes.
TEST(Store, RejectsOffsetsStoredAsFloatingPoint) {
  const auto path = (temp_dir() / "float_offsets.h5").string();
  write_dataset(small_dataset(3, 2), path);
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  H5Ldelete(f, "episode_offsets", H5P_DEFAULT);
  const Dataset ds = small_dataset(3, 2);
  std::vector<double> offsets(ds.episode_offsets.begin(), ds.episode_offsets.end());
  offsets[1] += 0.5;
  const hsize_t n = offsets.size();
  hid_t space = H5Screate_simple(1, &n, nullptr);
  hid_t set = H5Dcreate2(f, "episode_offsets", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(set, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, offsets.data());
  H5Dclose(set);
  H5Sclose(space);
  H5Fclose(f);
  try {
    read_dataset(path);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("float_offsets.h5: 'episode_offsets' is stored as floating point, expected integers"),
              std::string::npos)
        << e.what();
  }
}

// ...but h5py's numpy bools (an enum over int8) are integers, as before.
TEST(Store, ReadsBoolColumnsAsNumbers) {
  const auto path = (temp_dir() / "bool_column.h5").string();
  const Dataset ds = small_dataset(3, 2);
  write_dataset(ds, path);
  hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
  hid_t bool_type = H5Tenum_create(H5T_NATIVE_INT8);
  int8_t no = 0, yes = 1;
  H5Tenum_insert(bool_type, "FALSE", &no);
  H5Tenum_insert(bool_type, "TRUE", &yes);
  std::vector<int8_t> flags(ds.num_episodes(), 0);
  flags[0] = 1;
  const hsize_t n = flags.size();
  hid_t space = H5Screate_simple(1, &n, nullptr);
  hid_t group = H5Gopen2(f, "episodes", H5P_DEFAULT);
  if (group < 0) group = H5Gcreate2(f, "episodes", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  hid_t set = H5Dcreate2(group, "flag", bool_type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
  H5Dwrite(set, bool_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, flags.data());
  H5Dclose(set);
  H5Gclose(group);
  H5Sclose(space);
  H5Tclose(bool_type);
  H5Fclose(f);
  const Dataset back = read_dataset(path);
  const MetaColumn* col = back.meta("flag");
  ASSERT_NE(col, nullptr);
  ASSERT_TRUE(col->is_numeric);
  EXPECT_EQ(col->numbers[0], 1.0);
  EXPECT_EQ(col->numbers[1], 0.0);
}

TEST(Dataset, CountsAndStats) {
  Dataset ds = small_dataset(2, 2);
  const auto counts = count_classes(ds);
  EXPECT_EQ(counts.episodes, (std::vector<std::size_t>{3, 2}));
  EXPECT_EQ(counts.readings[0] + counts.readings[1], ds.num_readings());
  const auto st = channel_stats(ds);
  double m = 0;
  for (std::size_t i = 0; i < ds.num_readings(); ++i) m += ds.readings[i * 2];
  EXPECT_NEAR(st.mean[0], m / double(ds.num_readings()), 1e-9);
}

// Issue 20: the numeric arrays carry HDF5's Fletcher32 checksum, so a
// flipped bit in /readings is a one-line "damaged" error naming the file,
// never a reading that silently changed. Every flip below is tried alone.
TEST(Store, FlippedBitInReadingsIsCaughtByFletcher32) {
  const auto dir = temp_dir();
  Dataset ds;
  for (int c = 0; c < 15; ++c) ds.channels.push_back("m" + std::to_string(c));
  ds.classes = {"a", "b"};
  ds.rate_hz = 400;
  std::vector<float> rows(40000 * 15);  // 2.4 MB: three chunks
  for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = 1000.0f + float(i % 7919) * 0.37f + float(i) * 1e-3f;
  ds.add_episode(rows.data(), 20000, 0);
  ds.add_episode(rows.data() + 20000 * 15, 20000, 1);
  const auto good = (dir / "flip_good.h5").string();
  write_dataset(ds, good);
  std::string bytes;
  {
    std::ifstream f(good, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), {});
  }
  // Where each chunk's rows lie in the file (chunks of 1 MiB / 60 bytes =
  // 17,476 rows): search for the chunk's first 64 bytes.
  const std::size_t chunk_rows = (std::size_t(1) << 20) / 60;
  std::vector<std::pair<std::size_t, std::size_t>> chunks;  // file offset, bytes
  for (std::size_t row = 0; row < 40000; row += chunk_rows) {
    const auto at = bytes.find(std::string(reinterpret_cast<const char*>(rows.data() + row * 15), 64));
    ASSERT_NE(at, std::string::npos) << row;
    chunks.push_back({at, std::min(chunk_rows, 40000 - row) * 60});
  }
  ASSERT_EQ(chunks.size(), 3u);
  const auto bad = (dir / "flip_bad.h5").string();
  int caught = 0, tried = 0;
  for (const auto& [s, n] : chunks)
    for (std::size_t k = 0; k < 10; ++k) {
      std::string b = bytes;
      const std::size_t pos = s + 1 + k * (n / 10);  // spread over the chunk's rows
      ASSERT_LT(pos, b.size());
      b[pos] = char(b[pos] ^ (1 << (k % 8)));
      std::ofstream(bad, std::ios::binary | std::ios::trunc) << b;
      ++tried;
      try {
        read_dataset(bad);
        ADD_FAILURE() << "flip at byte " << pos << " read without a word";
      } catch (const Error& e) {
        const std::string w = e.what();
        EXPECT_EQ(w.find(bad + ": damaged dataset file: 'readings' fails its Fletcher32 checksum"), 0u) << w;
        EXPECT_EQ(w.find('\n'), std::string::npos);
        caught += w.find("Fletcher32") != std::string::npos;
      }
    }
  EXPECT_EQ(caught, tried);
  // h5py reads the chunked, checksummed file as before (it is plain HDF5).
  EXPECT_EQ(read_dataset(good).readings, ds.readings);
}

// Found by fuzz_hdf5 (issue 20): a damaged dataspace claiming 2^40 readings
// made read_dataset reserve 66 TB (std::bad_alloc, no file named). Now the
// claim is checked against what the file can hold before any allocation.
TEST(Store, DatasetClaimingMoreThanTheFileHoldsIsRefused) {
  const auto dir = temp_dir();
  const auto path = (dir / "huge_claim.h5").string();
  write_dataset(small_dataset(15, 4), path);
  {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    ASSERT_GE(H5Ldelete(f, "readings", H5P_DEFAULT), 0);
    const hsize_t dims[2] = {hsize_t(1) << 40, 15}, chunk[2] = {1024, 15};
    const hid_t space = H5Screate_simple(2, dims, nullptr), dcpl = H5Pcreate(H5P_DATASET_CREATE);
    H5Pset_chunk(dcpl, 2, chunk);
    const hid_t d = H5Dcreate2(f, "readings", H5T_NATIVE_FLOAT, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
    ASSERT_GE(d, 0);  // never written: no chunk is stored, the file stays small
    H5Dclose(d);
    H5Pclose(dcpl);
    H5Sclose(space);
    H5Fclose(f);
  }
  try {
    read_dataset(path);
    FAIL() << "read a dataset of 2^40 readings from a " << fs::file_size(path) << "-byte file";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": 'readings' claims 16492674416640 values, more than the file's"),
              std::string::npos)
        << e.what();
  }
}

// ---- camera frames (/frames) ---------------------------------------------------

namespace {

// small_dataset with two frames per episode: fake "files" (src/ has no codec;
// the store keeps bytes, datasets/frames.hpp decodes them).
Dataset with_frames() {
  Dataset ds = small_dataset(3, 2);
  Frames& fr = ds.frames;
  fr.width = 64;
  fr.height = 48;
  fr.fps = 53.3;
  fr.sensor_x = 32;
  fr.sensor_y = 24;
  fr.crop = 36;
  fr.byte_offsets = {0};
  fr.episode_offsets = {0};
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    if (e != 2)  // an episode without frames is allowed
      for (int k = 0; k < 2; ++k) {
        for (int b = 0; b < 5 + k + int(e); ++b) fr.encoded.push_back(uint8_t(17 * e + 3 * k + b));
        fr.byte_offsets.push_back(int64_t(fr.encoded.size()));
        fr.reading.push_back(ds.episode_offsets[e] + k);
        fr.timestamps.push_back(0.0025 * k);
      }
    fr.episode_offsets.push_back(int64_t(fr.reading.size()));
  }
  return ds;
}

}  // namespace

TEST(StoreFrames, RoundTripKeepsEveryByteAndAttribute) {
  const Dataset ds = with_frames();
  const auto path = (temp_dir() / "frames.h5").string();
  write_dataset(ds, path);
  const Dataset back = read_dataset(path);
  const Frames &a = ds.frames, &b = back.frames;
  EXPECT_EQ(b.encoded, a.encoded);
  EXPECT_EQ(b.byte_offsets, a.byte_offsets);
  EXPECT_EQ(b.episode_offsets, a.episode_offsets);
  EXPECT_EQ(b.reading, a.reading);
  EXPECT_EQ(b.timestamps, a.timestamps);
  EXPECT_EQ(b.width, 64);
  EXPECT_EQ(b.height, 48);
  EXPECT_EQ(b.fps, 53.3);
  EXPECT_EQ(b.sensor_x, 32.0);
  EXPECT_EQ(b.sensor_y, 24.0);
  EXPECT_EQ(b.crop, 36);
  EXPECT_EQ(b.episode_frames(2), 0u);
  // A file without frames reads as before: no frames.
  write_dataset(small_dataset(3, 2), path);
  EXPECT_TRUE(read_dataset(path).frames.empty());
}

TEST(StoreFrames, ValidateNamesTheFileAndTheFault) {
  struct Case {
    const char* what;
    void (*spoil)(Frames&);
    const char* needle;
  };
  const Case cases[] = {
      {"no size", [](Frames& f) { f.width = 0; }, "frames: size 0 x 48"},
      {"nan fps", [](Frames& f) { f.fps = std::nan(""); }, "fps"},
      {"negative crop", [](Frames& f) { f.crop = -2; }, "crop"},
      {"timestamps short", [](Frames& f) { f.timestamps.pop_back(); }, "timestamps have 7 entries, expected one per frame (8)"},
      {"byte offsets short", [](Frames& f) { f.byte_offsets.pop_back(); }, "byte_offsets have 8 entries"},
      {"byte offsets not growing", [](Frames& f) { f.byte_offsets[3] = f.byte_offsets[2]; }, "frame 2 has no bytes"},
      {"bytes missing", [](Frames& f) { f.encoded.pop_back(); }, "but encoded holds"},
      {"episode offsets short", [](Frames& f) { f.episode_offsets.pop_back(); }, "episode_offsets have 5 entries, expected episodes + 1 = 6"},
      {"episode offsets decrease", [](Frames& f) { f.episode_offsets[1] = 3, f.episode_offsets[2] = 2; }, "decrease at episode 1"},
      {"reading in another episode", [](Frames& f) { f.reading[0] = 4; }, "frame 0 of episode 0 is tied to reading 4, outside the episode's readings 0..2"},
      {"back in time", [](Frames& f) { f.timestamps[1] = -1; }, "frame 1 of episode 0 goes back in time"},
      {"time not finite", [](Frames& f) { f.timestamps[0] = std::nan(""); }, "not finite"},
  };
  for (const auto& c : cases) {
    Dataset ds = with_frames();
    c.spoil(ds.frames);
    try {
      ds.validate("data.h5");
      ADD_FAILURE() << c.what << ": accepted";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("data.h5: frames: ", 0), 0u) << c.what << ": " << m;
      EXPECT_NE(m.find(c.needle), std::string::npos) << c.what << ": " << m;
    }
  }
  // A damaged /frames in a file is refused naming the file, and nothing is half read.
  const auto path = (temp_dir() / "bad_frames.h5").string();
  write_dataset(with_frames(), path);
  {
    const hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    ASSERT_GE(H5Ldelete(f, "frames/reading", H5P_DEFAULT), 0);
    H5Fclose(f);
  }
  try {
    read_dataset(path);
    FAIL() << "read a /frames without 'reading'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": missing dataset 'frames/reading'"), std::string::npos) << e.what();
  }
}
