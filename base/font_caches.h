// Cairo's and fontconfig's caches live for the whole process; LeakSanitizer reports them at exit
// (1,016 bytes in 12 allocations inside libfontconfig per process that drew a figure). Every
// drawing that renders text calls ReleaseFontCachesAtExit() first: the first call registers an
// atexit handler that releases both (cairo_debug_reset_static_data, then FcFini), after main
// returns, when no thread draws any more.
#ifndef BEVEL_BASE_FONT_CACHES_H_
#define BEVEL_BASE_FONT_CACHES_H_

namespace bevel {

void ReleaseFontCachesAtExit();

}  // namespace bevel

#endif  // BEVEL_BASE_FONT_CACHES_H_
