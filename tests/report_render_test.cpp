// The certificate renders: headless Chromium (Debian `chromium`, installed by scripts/setup) turns
// the certificate that verify_e2e_test wrote (FOGCAL_CERTIFICATE_DIR, a ctest fixture) into a PNG
// screenshot, an A4 PDF and its DOM after layout. The PNG is decoded (zlib, PNG filters undone)
// and must not be one colour; the PDF must be a PDF of some substance; the DOM must hold the
// certificate's text and its inline SVG plots. A missing chromium fails: it is part of the suite.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "temp_dir.hpp"

namespace fs = std::filesystem;

namespace {

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string chromium() {
  for (const char* dir : {"/usr/bin", "/usr/local/bin", "/bin"})
    if (fs::exists(fs::path(dir) / "chromium")) return (fs::path(dir) / "chromium").string();
  return {};
}

/// Runs chromium headless on `url` with `action` (one of --screenshot=…, --print-to-pdf=…,
/// --dump-dom); stdout to `out`. Its own profile directory: nothing of the user's is read.
int run_chromium(const std::string& exe, const fs::path& profile, const std::string& action, const std::string& url, const fs::path& out) {
  const std::string cmd = "'" + exe + "' --headless --no-sandbox --disable-gpu --no-first-run --disable-extensions " +
                          "--user-data-dir='" + profile.string() + "' --window-size=1000,1600 --no-pdf-header-footer " + action +
                          " '" + url + "' >'" + out.string() + "' 2>/dev/null";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::uint32_t be32(const std::string& s, std::size_t at) {
  return (std::uint32_t(std::uint8_t(s[at])) << 24) | (std::uint32_t(std::uint8_t(s[at + 1])) << 16) |
         (std::uint32_t(std::uint8_t(s[at + 2])) << 8) | std::uint32_t(std::uint8_t(s[at + 3]));
}

struct Image {
  std::uint32_t width = 0, height = 0, channels = 0;
  std::vector<std::uint8_t> pixels;  // rows of width × channels bytes
};

/// An 8-bit greyscale, RGB or RGBA PNG, non-interlaced (what Chromium writes), decoded.
Image decode_png(const std::string& png) {
  Image img;
  if (png.size() < 8 || png.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0) throw std::runtime_error("not a PNG");
  std::string idat;
  int colour = -1, depth = 0, interlace = 0;
  for (std::size_t at = 8; at + 12 <= png.size();) {
    const std::uint32_t n = be32(png, at);
    const std::string type = png.substr(at + 4, 4);
    if (at + 12 + n > png.size()) throw std::runtime_error("truncated PNG chunk " + type);
    if (type == "IHDR") {
      img.width = be32(png, at + 8);
      img.height = be32(png, at + 12);
      depth = std::uint8_t(png[at + 16]);
      colour = std::uint8_t(png[at + 17]);
      interlace = std::uint8_t(png[at + 20]);
    } else if (type == "IDAT") {
      idat += png.substr(at + 8, n);
    } else if (type == "IEND") {
      break;
    }
    at += 12 + n;
  }
  if (depth != 8 || interlace != 0 || (colour != 0 && colour != 2 && colour != 6))
    throw std::runtime_error("PNG not 8-bit grey/RGB/RGBA non-interlaced");
  img.channels = colour == 0 ? 1 : colour == 2 ? 3 : 4;
  const std::size_t stride = std::size_t(img.width) * img.channels;
  std::vector<std::uint8_t> raw((stride + 1) * img.height);
  uLongf size = static_cast<uLongf>(raw.size());
  if (uncompress(raw.data(), &size, reinterpret_cast<const Bytef*>(idat.data()), static_cast<uLong>(idat.size())) != Z_OK ||
      size != raw.size())
    throw std::runtime_error("PNG image data does not inflate to its size");
  img.pixels.resize(stride * img.height);
  const std::size_t bpp = img.channels;
  for (std::size_t y = 0; y < img.height; ++y) {
    const std::uint8_t filter = raw[y * (stride + 1)];
    const std::uint8_t* in = &raw[y * (stride + 1) + 1];
    std::uint8_t* out = &img.pixels[y * stride];
    const std::uint8_t* up = y > 0 ? &img.pixels[(y - 1) * stride] : nullptr;
    for (std::size_t x = 0; x < stride; ++x) {
      const int a = x >= bpp ? out[x - bpp] : 0, b = up ? up[x] : 0, c = (up && x >= bpp) ? up[x - bpp] : 0;
      int pred = 0;
      switch (filter) {
        case 0: pred = 0; break;
        case 1: pred = a; break;
        case 2: pred = b; break;
        case 3: pred = (a + b) / 2; break;
        case 4: {
          const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
          pred = (pa <= pb && pa <= pc) ? a : pb <= pc ? b : c;
          break;
        }
        default: throw std::runtime_error("PNG filter type " + std::to_string(filter));
      }
      out[x] = static_cast<std::uint8_t>(in[x] + pred);
    }
  }
  return img;
}

TEST(ReportRender, TheCertificateRendersInHeadlessChromium) {
  const fs::path html = fs::path(FOGCAL_CERTIFICATE_DIR) / "certificate.html";
  ASSERT_TRUE(fs::exists(html)) << html << " missing: verify_e2e_test writes it (ctest runs it first, a fixture)";
  const std::string exe = chromium();
  ASSERT_FALSE(exe.empty()) << "chromium is not installed: scripts/setup installs it (Debian package chromium)";
  fogcal::test::TempDir dir("fogcal-render");
  const std::string url = "file://" + fs::absolute(html).string();
  const fs::path png = dir.dir() / "certificate.png", pdf = dir.dir() / "certificate.pdf", dom = dir.dir() / "dom.html";
  const fs::path log = dir.dir() / "chromium.out";

  ASSERT_EQ(run_chromium(exe, dir.dir() / "profile", "--screenshot='" + png.string() + "'", url, log), 0);
  const Image img = decode_png(read_file(png));
  EXPECT_EQ(img.width, 1000u);
  EXPECT_EQ(img.height, 1600u);
  std::set<std::uint32_t> colours;
  std::size_t dark = 0;  // text, lines, marks: well below the page's white
  for (std::size_t i = 0; i + img.channels <= img.pixels.size(); i += img.channels) {
    std::uint32_t key = 0;
    int sum = 0;
    for (std::size_t k = 0; k < std::min<std::size_t>(img.channels, 3); ++k) {
      key = key << 8 | img.pixels[i + k];
      sum += img.pixels[i + k];
    }
    colours.insert(key);
    dark += sum < 3 * 128;
  }
  EXPECT_GT(colours.size(), 50u) << "the screenshot is (nearly) one colour";
  const double dark_share = static_cast<double>(dark) / (double(img.width) * img.height);
  EXPECT_GT(dark_share, 0.005) << "no text on the screenshot";
  EXPECT_LT(dark_share, 0.5) << "the screenshot is mostly dark";

  ASSERT_EQ(run_chromium(exe, dir.dir() / "profile", "--print-to-pdf='" + pdf.string() + "'", url, log), 0);
  const std::string p = read_file(pdf);
  EXPECT_TRUE(p.starts_with("%PDF-")) << p.substr(0, 16);
  EXPECT_NE(p.rfind("%%EOF"), std::string::npos);
  EXPECT_GT(p.size(), 30'000u) << "a certificate of several pages with plots is more than this";
  // A4 portrait pages (210 × 297 mm: 595.3 × 841.9 pt), as the @page rule asks; more than one.
  std::size_t pages = 0;
  for (std::size_t at = p.find("/MediaBox ["); at != std::string::npos; at = p.find("/MediaBox [", at + 1)) {
    double x0 = -1, y0 = -1, x1 = 0, y1 = 0;
    std::istringstream(p.substr(at + 11, 60)) >> x0 >> y0 >> x1 >> y1;
    EXPECT_TRUE(x0 == 0 && y0 == 0 && std::abs(x1 - 595.3) < 1.0 && std::abs(y1 - 841.9) < 1.0)
        << "not an A4 page: " << p.substr(at, 48);
    ++pages;
  }
  EXPECT_GE(pages, 2u);

  ASSERT_EQ(run_chromium(exe, dir.dir() / "profile", "--dump-dom", url, dom), 0);
  const std::string d = read_file(dom);
  for (const char* expected : {"Calibration certificate", "SIM-11", "Paper's specification", "PASS", "content_sha256",
                               "Coefficients loaded into the probe", "Verification at 8 stations", "Inclination error against set inclination",
                               "Azimuth error against set inclination", "Normalised residual of every static point",
                               "Allan deviation of the gyros", "<svg"})
    EXPECT_NE(d.find(expected), std::string::npos) << "the rendered DOM lacks '" << expected << "'";
}

}  // namespace
