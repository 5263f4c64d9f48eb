// Without --config=fuzz there is no libFuzzer to supply main(): this one runs
// LLVMFuzzerTestOneInput once on each file named on the command line (a directory: on each
// file in it), so that a finding reproduces under a GCC build too, e.g.
//   bazel run --config=asan //tests/fuzz:table_fuzzer -- $PWD/tests/fuzz/findings/table_fuzzer-1
#ifndef BEVEL_FUZZ

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

int ran = 0;

int RunFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::fprintf(stderr, "cannot read %s\n", path.c_str());
    return 1;
  }
  const std::vector<char> bytes((std::istreambuf_iterator<char>(in)),
                                std::istreambuf_iterator<char>());
  std::fprintf(stderr, "running %s (%zu bytes)\n", path.c_str(), bytes.size());
  LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  ++ran;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  int failed = 0;
  for (int i = 1; i < argc; ++i) {
    if (std::filesystem::is_directory(argv[i])) {
      for (const auto& entry : std::filesystem::directory_iterator(argv[i])) {
        if (entry.is_regular_file()) failed += RunFile(entry.path().string());
      }
    } else {
      failed += RunFile(argv[i]);
    }
  }
  std::fprintf(stderr, "ran %d input(s), %d unreadable\n", ran, failed);
  return failed == 0 ? 0 : 1;
}

#endif  // BEVEL_FUZZ
