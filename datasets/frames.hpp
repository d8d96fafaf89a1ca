// Camera frames as images: decoding the encoded frames a Dataset keeps
// (src/dataset.hpp, Frames), encoding new ones, and the crop around the
// sensor that the image classifier sees. OpenCV stays in frames.cpp.
//
//   plies::Image im = plies::dataset_frame(ds, f, "data.h5");   // frame f, 8-bit BGR
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies {

// An 8-bit colour image, BGR (OpenCV's order), row-major [height, width, 3].
struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> bgr;
  bool empty() const { return bgr.empty(); }
  const uint8_t* pixel(int x, int y) const { return bgr.data() + (std::size_t(y) * width + x) * 3; }
};

// Decodes JPEG or PNG bytes into a 3-channel image (grey or alpha images are
// converted). Throws plies::Error("<where>: ...") when the bytes are no image.
Image decode_frame(const uint8_t* bytes, std::size_t n, const std::string& where);
// Reads an image file (PNG or JPEG); plies::Error naming the file.
Image read_image_file(const std::string& path);

// Encodes as JPEG (quality 1..100) or PNG (quality 0: lossless).
std::vector<uint8_t> encode_frame(const Image& im, int jpeg_quality);
// Writes a PNG; plies::Error naming the file.
void write_png(const Image& im, const std::string& path);

// Frame f of `ds`, decoded; checks that it has the size the dataset says.
// `where` names the dataset in errors (e.g. its file).
Image dataset_frame(const Dataset& ds, std::size_t f, const std::string& where);

// The square crop of side `side` centred on (cx, cy), resized to `out`
// pixels (area interpolation when shrinking); parts outside the frame are
// filled by replicating the border, as a fixed crop near the edge would need.
Image crop_resize(const Image& im, double cx, double cy, int side, int out);

// A frame file read as stored: its bytes (kept untouched, as an import
// stores them) and the decoded image. Only 8-bit 3-channel colour PNG or
// JPEG is accepted: plies::Error naming the file and what it holds
// otherwise (a grey, alpha or 16-bit image; no image at all).
struct FrameFile {
  std::vector<uint8_t> bytes;
  Image image;
};
FrameFile read_frame_file(const std::string& path);

// A contact sheet like the reference's Fig. 3.3: a title, then rows of
// captioned square cells with each row's name on its left. An empty image
// leaves its cell blank. Cells are shown at cell_px x cell_px.
struct SheetCell {
  Image image;
  std::string caption;
};
Image contact_sheet(const std::string& title, const std::vector<std::string>& row_names,
                    const std::vector<std::vector<SheetCell>>& rows, int cell_px);

}  // namespace plies
