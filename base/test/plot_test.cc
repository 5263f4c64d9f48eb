#include "base/plot.h"

#include <cairo/cairo.h>
#include <fontconfig/fontconfig.h>
#include <png.h>

#include <cstdlib>
#include <string>

#include "base/status_matchers.h"
#include "gtest/gtest.h"

namespace bevel {
namespace {

TEST(PlotTest, DrawsSeriesInTheirColours) {
  Figure fig(400, 300, 1, 1);
  Panel& p = fig.panel(0);
  p.title = "t";
  p.x_label = "x";
  p.y_label = "y";
  p.series.push_back({"red line", {0, 1}, {0.5, 0.5}, "#ff0000"});
  p.x_min = 0;
  p.x_max = 1;
  p.y_min = 0;
  p.y_max = 1;
  const std::string path = std::string(std::getenv("TEST_TMPDIR")) + "/plot.png";
  ASSERT_OK(fig.WritePng(path));

  png_image image = {};
  image.version = PNG_IMAGE_VERSION;
  ASSERT_NE(png_image_begin_read_from_file(&image, path.c_str()), 0) << image.message;
  image.format = PNG_FORMAT_RGB;
  std::string pixels(PNG_IMAGE_SIZE(image), '\0');
  ASSERT_NE(png_image_finish_read(&image, nullptr, pixels.data(), 0, nullptr), 0);
  ASSERT_EQ(image.width, 400u);
  ASSERT_EQ(image.height, 300u);
  auto red = [&](int x, int y) {
    const auto* px = reinterpret_cast<const unsigned char*>(&pixels[(y * 400 + x) * 3]);
    return px[0] > 200 && px[1] < 60 && px[2] < 60;
  };
  // The plot area spans x in [70, 380] and y in [40, 245]; y = 0.5 is its middle row.
  int red_in_middle = 0, red_elsewhere = 0;
  for (int x = 100; x < 250; ++x) {  // left of the legend
    for (int y = 40; y < 245; ++y) {
      if (red(x, y)) (std::abs(y - 142) <= 2 ? red_in_middle : red_elsewhere)++;
    }
  }
  EXPECT_GT(red_in_middle, 120);
  EXPECT_EQ(red_elsewhere, 0);
}

TEST(PlotTest, UnwritablePathIsAnError) {
  // A path under a regular file cannot be created.
  const std::string file = std::string(std::getenv("TEST_TMPDIR")) + "/plain";
  Figure fig(100, 100, 1, 1);
  ASSERT_OK(fig.WritePng(file));
  EXPECT_FALSE(fig.WritePng(file + "/x.png").ok());
}

}  // namespace
}  // namespace bevel
