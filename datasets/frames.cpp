#include "datasets/frames.hpp"

#include <cmath>
#include <fstream>
#include <iterator>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <png.h>

#include <cstring>

#include "src/atomic_file.hpp"
#include "src/error.hpp"

namespace plies {

namespace {

Image from_mat(const cv::Mat& m) {
  Image im;
  im.width = m.cols;
  im.height = m.rows;
  im.bgr.resize(std::size_t(m.cols) * m.rows * 3);
  cv::Mat dst(m.rows, m.cols, CV_8UC3, im.bgr.data());
  m.copyTo(dst);
  return im;
}

cv::Mat as_mat(const Image& im) {
  return cv::Mat(im.height, im.width, CV_8UC3, const_cast<uint8_t*>(im.bgr.data()));
}

}  // namespace

Image decode_frame(const uint8_t* bytes, std::size_t n, const std::string& where) {
  if (n == 0) throw Error(where + ": empty image");
  cv::Mat m;
  try {
    m = cv::imdecode(cv::Mat(1, int(n), CV_8U, const_cast<uint8_t*>(bytes)), cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw Error(where + ": not a PNG or JPEG image (" + e.what() + ")");
  }
  if (m.empty() || m.type() != CV_8UC3) throw Error(where + ": not a PNG or JPEG image");
  return from_mat(m);
}

Image read_image_file(const std::string& path) {
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw Error(path + ": cannot read the image (" + e.what() + ")");
  }
  if (m.empty()) throw Error(path + ": cannot read the image (missing, or not a PNG or JPEG)");
  return from_mat(m);
}

std::vector<uint8_t> encode_frame(const Image& im, int jpeg_quality) {
  if (im.width <= 0 || im.height <= 0 || im.bgr.size() != std::size_t(im.width) * im.height * 3)
    throw Error("encode_frame: image of " + std::to_string(im.width) + " x " + std::to_string(im.height) +
                " holds " + std::to_string(im.bgr.size()) + " bytes");
  std::vector<uint8_t> out;
  const bool png = jpeg_quality <= 0;
  std::vector<int> params = png ? std::vector<int>{cv::IMWRITE_PNG_COMPRESSION, 3}
                                : std::vector<int>{cv::IMWRITE_JPEG_QUALITY, std::min(100, jpeg_quality)};
  if (!cv::imencode(png ? ".png" : ".jpg", as_mat(im), out, params)) throw Error("encode_frame: OpenCV failed");
  return out;
}

void write_png(const Image& im, const std::string& path) {
  // Encoded in memory, then written atomically (src/atomic_file.hpp): a
  // failed or killed write leaves no partial PNG.
  const std::vector<uint8_t> bytes = encode_frame(im, 0);
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    if (!f) throw Error(path + ": cannot write the image");
  }
  out.commit();
}

Image dataset_frame(const Dataset& ds, std::size_t f, const std::string& where) {
  const Frames& fr = ds.frames;
  if (f >= fr.size()) throw Error(where + ": frame " + std::to_string(f) + " of " + std::to_string(fr.size()));
  const auto b = fr.byte_offsets[f], e = fr.byte_offsets[f + 1];
  const std::string at = where + ": frame " + std::to_string(f);
  Image im = decode_frame(fr.encoded.data() + b, std::size_t(e - b), at);
  if (im.width != fr.width || im.height != fr.height)
    throw Error(at + " is " + std::to_string(im.width) + " x " + std::to_string(im.height) + ", expected " +
                std::to_string(fr.width) + " x " + std::to_string(fr.height) + " like every frame of the file");
  return im;
}

Image crop_resize(const Image& im, double cx, double cy, int side, int out) {
  if (side <= 0 || out <= 0) throw Error("crop_resize: crop " + std::to_string(side) + " to " + std::to_string(out));
  const int x0 = int(std::lround(cx - side / 2.0)), y0 = int(std::lround(cy - side / 2.0));
  cv::Mat src = as_mat(im), crop;
  // Border replication for the parts of the crop outside the frame.
  const int l = std::max(0, -x0), t = std::max(0, -y0);
  const int r = std::max(0, x0 + side - im.width), b = std::max(0, y0 + side - im.height);
  if (l || t || r || b) {
    cv::Mat padded;
    cv::copyMakeBorder(src, padded, t, b, l, r, cv::BORDER_REPLICATE);
    crop = padded(cv::Rect(x0 + l, y0 + t, side, side));
  } else {
    crop = src(cv::Rect(x0, y0, side, side));
  }
  Image res;
  res.width = res.height = out;
  res.bgr.resize(std::size_t(out) * out * 3);
  cv::Mat dst(out, out, CV_8UC3, res.bgr.data());
  if (out == side) crop.copyTo(dst);
  else cv::resize(crop, dst, dst.size(), 0, 0, out < side ? cv::INTER_AREA : cv::INTER_LINEAR);
  return res;
}

namespace {

// The checks on a frame's decoded samples, one message for PNG and JPEG.
void require_8bit_colour(const std::string& path, int bits, int channels) {
  if (bits != 8) throw Error(path + ": " + std::to_string(bits) + "-bit samples, expected an 8-bit colour frame");
  if (channels != 3)
    throw Error(path + ": " + std::to_string(channels) + " channel" + (channels == 1 ? "" : "s") +
                (channels == 1 ? " (grey)" : channels == 4 ? " (with alpha)" : "") + ", expected a 3-channel colour frame");
}

// PNGs through libpng's simplified API rather than OpenCV: under OpenCV,
// libpng's default handler prints "libpng error: ..." on stderr beside
// plies' own line. Here its reason (a bad CRC, a cut IDAT) is part of the
// one line, and every chunk and the whole zlib stream are checked.
Image read_png(const std::vector<uint8_t>& b, const std::string& path) {
  png_image png;
  std::memset(&png, 0, sizeof png);
  png.version = PNG_IMAGE_VERSION;
  struct Free {
    png_image* p;
    ~Free() { png_image_free(p); }
  } free_it{&png};
  if (!png_image_begin_read_from_memory(&png, b.data(), b.size()))
    throw Error(path + ": damaged PNG (" + png.message + ")");
  require_8bit_colour(path, (png.format & PNG_FORMAT_FLAG_LINEAR) ? 16 : 8, int(PNG_IMAGE_SAMPLE_CHANNELS(png.format)));
  // A header can claim any size, and the buffer is allocated before libpng
  // finds the data missing (20000 x 20000 asked for 1.2 GB); a webcam frame
  // is far below 8192 x 8192.
  if (uint64_t(png.width) * png.height > (uint64_t(1) << 26))
    throw Error(path + ": " + std::to_string(png.width) + " x " + std::to_string(png.height) +
                " pixels, more than a camera frame can be (at most 8192 x 8192)");
  png.format = PNG_FORMAT_BGR;
  Image im;
  im.width = int(png.width);
  im.height = int(png.height);
  im.bgr.resize(PNG_IMAGE_SIZE(png));
  if (!png_image_finish_read(&png, nullptr, im.bgr.data(), 0, nullptr))
    throw Error(path + ": damaged PNG (" + png.message + ")");
  return im;
}

}  // namespace

FrameFile read_frame_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open the frame");
  FrameFile out;
  out.bytes.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  if (out.bytes.empty()) throw Error(path + ": empty file, expected a PNG or JPEG frame");
  // libjpeg decodes a truncated JPEG with a grey bottom and only a warning on
  // stderr; its end-of-image marker (FF D9) is missing then. Some cameras
  // append a few bytes after it: look in the last KiB.
  const auto& b = out.bytes;
  if (b.size() >= 3 && b[0] == 0xFF && b[1] == 0xD8 && b[2] == 0xFF) {
    bool eoi = false;
    for (std::size_t i = b.size() - 1; i > 0 && i + 1024 >= b.size() && !eoi; --i) eoi = b[i - 1] == 0xFF && b[i] == 0xD9;
    if (!eoi) throw Error(path + ": truncated JPEG (no end-of-image marker); copy the frame again");
  }
  if (b.size() >= 8 && std::memcmp(b.data(), "\x89PNG\r\n\x1a\n", 8) == 0) {
    out.image = read_png(b, path);
    return out;
  }
  cv::Mat m;
  try {
    m = cv::imdecode(cv::Mat(1, int(out.bytes.size()), CV_8U, out.bytes.data()), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw Error(path + ": not a PNG or JPEG image (" + e.what() + ")");
  }
  if (m.empty()) throw Error(path + ": not a PNG or JPEG image (corrupt or another format)");
  require_8bit_colour(path, int(m.elemSize1() * 8), m.channels());
  out.image = from_mat(m);
  return out;
}

Image contact_sheet(const std::string& title, const std::vector<std::string>& row_names,
                    const std::vector<std::vector<SheetCell>>& rows, int cell_px) {
  if (cell_px < 16 || cell_px > 2048) throw Error("contact_sheet: cell size " + std::to_string(cell_px) + " px");
  std::size_t cols = 0;
  for (const auto& r : rows) cols = std::max(cols, r.size());
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double cap_scale = std::clamp(cell_px / 520.0, 0.3, 0.8), name_scale = cap_scale * 1.3;
  int base = 0;
  const int cap_h = cv::getTextSize("Ag", font, cap_scale, 1, &base).height + base + 8;
  int name_w = 0;
  for (const auto& n : row_names) name_w = std::max(name_w, cv::getTextSize(n, font, name_scale, 2, &base).width);
  const int margin = 12, gap = 6, left = name_w + 2 * margin, top = 44;
  const int W = left + int(cols) * (cell_px + gap) + margin, H = top + int(rows.size()) * (cell_px + cap_h + gap) + margin;
  cv::Mat sheet(H, std::max(W, 320), CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(sheet, title, cv::Point(margin, 28), font, 0.6, cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const int y0 = top + int(r) * (cell_px + cap_h + gap);
    if (r < row_names.size())
      cv::putText(sheet, row_names[r], cv::Point(margin, y0 + cell_px / 2), font, name_scale, cv::Scalar(20, 20, 20), 2,
                  cv::LINE_AA);
    for (std::size_t c = 0; c < rows[r].size(); ++c) {
      const int x0 = left + int(c) * (cell_px + gap);
      const SheetCell& cell = rows[r][c];
      cv::rectangle(sheet, cv::Rect(x0, y0, cell_px, cell_px), cv::Scalar(230, 230, 230), cv::FILLED);
      if (!cell.image.empty()) {
        cv::Mat dst = sheet(cv::Rect(x0, y0, cell_px, cell_px));
        cv::Mat src = as_mat(cell.image);
        if (src.cols == cell_px && src.rows == cell_px) src.copyTo(dst);
        else cv::resize(src, dst, dst.size(), 0, 0, src.cols > cell_px ? cv::INTER_AREA : cv::INTER_LINEAR);
      }
      double sc = cap_scale;  // shrink a long caption to its cell
      while (sc > 0.2 && cv::getTextSize(cell.caption, font, sc, 1, &base).width > cell_px - 4) sc *= 0.92;
      cv::putText(sheet, cell.caption, cv::Point(x0 + 2, y0 + cell_px + cap_h - 6), font, sc, cv::Scalar(40, 40, 40), 1,
                  cv::LINE_AA);
    }
  }
  return from_mat(sheet);
}

}  // namespace plies
