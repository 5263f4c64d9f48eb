#include "base/font_caches.h"

#include <fontconfig/fontconfig.h>

#include <cstdlib>
#include <mutex>

#include "cairo/cairo.h"

namespace bevel {

void ReleaseFontCachesAtExit() {
  static std::once_flag once;
  std::call_once(once, [] {
    std::atexit([] {
      cairo_debug_reset_static_data();
      FcFini();
    });
  });
}

}  // namespace bevel
