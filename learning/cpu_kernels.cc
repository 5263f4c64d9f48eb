#include "learning/cpu_kernels.h"

#include <climits>
#include <cstdlib>
#include <fstream>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace bevel::learning {
namespace {

constexpr char kAtenVariable[] = "ATEN_CPU_CAPABILITY";
constexpr char kDnnlVariable[] = "DNNL_MAX_CPU_ISA";

// Both libraries read their variable once, at their first kernel call, which comes after
// static initialization: setting them here is early enough for every bevel binary and for a
// library that loads bevel before it runs LibTorch. overwrite 0: the user's value stays.
const bool kPinned = [] {
  setenv(kAtenVariable, "avx2", /*overwrite=*/0);
  setenv(kDnnlVariable, "AVX2", /*overwrite=*/0);
  return true;
}();

std::string ValueOf(const char* name) {
  const char* value = std::getenv(name);
  return value != nullptr ? value : "unset";
}

}  // namespace

std::string LoadedBlas() {
  std::ifstream maps("/proc/self/maps");
  std::string line;
  while (std::getline(maps, line)) {
    const size_t slash = line.find('/');
    if (slash == std::string::npos) continue;
    const std::string path = line.substr(slash);
    const std::string name = path.substr(path.rfind('/') + 1);
    if (!absl::StartsWith(name, "libblas.so") && !absl::StartsWith(name, "libopenblas") &&
        !absl::StartsWith(name, "libmkl_rt")) {
      continue;
    }
    char real[PATH_MAX];
    return realpath(path.c_str(), real) != nullptr ? std::string(real) : path;
  }
  return "";
}

std::string DescribeCpuKernels() {
  (void)kPinned;
  std::string blas = LoadedBlas();
  // /usr/lib/x86_64-linux-gnu/atlas/libblas.so.3.10.3 -> atlas/libblas.so.3.10.3
  const std::vector<absl::string_view> parts = absl::StrSplit(blas, '/');
  if (parts.size() >= 2) {
    blas = absl::StrCat(parts[parts.size() - 2], "/", parts.back());
  }
  return absl::StrCat("ATen ", ValueOf(kAtenVariable), ", oneDNN ", ValueOf(kDnnlVariable),
                      ", BLAS ", blas.empty() ? "not loaded" : blas);
}

}  // namespace bevel::learning
