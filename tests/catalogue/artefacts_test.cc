// The catalogue's persisted artefacts (issue 29, family 2): a checkpoint with one flipped byte,
// one whose archive was altered with its file checksum made valid again, one truncated, and the
// refiner given a corrupted checkpoint: each a DataLoss naming the file, never an abort.
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "base/file.h"
#include "base/fnv.h"
#include "base/status_macros.h"
#include "bevel/refiner.h"
#include "gtest/gtest.h"
#include "learning/checkpoint.h"
#include "tests/catalogue/catalogue.h"

namespace bevel::catalogue {
namespace {

using C = absl::StatusCode;
constexpr size_t kHeaderBytes = 28;

// A valid checkpoint at <dir>/c.pt changed by `change` (its bytes in, the file's bytes out).
std::string Changed(const std::string& dir, std::string (*change)(const std::string&)) {
  const std::string path = dir + "/c.pt";
  EXPECT_TRUE(SaveTestCheckpoint(path).ok());
  const std::string bytes = *ReadFileToString(path);
  EXPECT_TRUE(WriteFileAtomically(path, change(bytes)).ok());
  return path;
}

absl::Status Load(const std::string& path) {
  learning::CheckpointMeta meta;
  return learning::LoadCheckpoint(path, &meta).status();
}

std::string FlipInTheMiddle(const std::string& b) {
  std::string out = b;
  out[b.size() / 2] = static_cast<char>(~out[b.size() / 2]);
  return out;
}

// The archive's pickled data records changed and the file checksum recomputed: LibTorch parses
// them, so its own checks (and the content checksum) must answer.
std::string FlipWithAValidChecksum(const std::string& b) {
  std::string payload = b.substr(kHeaderBytes);
  const size_t at = payload.find("data.pkl");
  for (size_t i = at + 40; i < at + 80 && i < payload.size(); ++i) payload[i] = '\xff';
  Fnv1a64 hash;
  hash.Mix(payload.data(), payload.size());
  return absl::StrCat("BEVELCKPT1\n", absl::Hex(hash.value(), absl::kZeroPad16), "\n", payload);
}

std::string Truncated(const std::string& b) { return b.substr(0, b.size() * 2 / 3); }

std::vector<Case> ArtefactCases() {
  return {
      Case{"artefacts",
           "a checkpoint with one flipped byte",
           [](const std::string& dir) { return Load(Changed(dir, FlipInTheMiddle)); },
           C::kDataLoss,
           {"c.pt", "corrupted", "checksum"}},
      Case{"artefacts",
           "a checkpoint's data.pkl altered, its file checksum made valid again",
           [](const std::string& dir) { return Load(Changed(dir, FlipWithAValidChecksum)); },
           C::kDataLoss,
           {"c.pt"}},
      Case{"artefacts",
           "a truncated checkpoint",
           [](const std::string& dir) { return Load(Changed(dir, Truncated)); },
           C::kDataLoss,
           {"c.pt", "checksum"}},
      Case{"artefacts",
           "the online refiner given a corrupted checkpoint",
           [](const std::string& dir) {
             return bevel::refiner::Refiner::Create(Changed(dir, FlipInTheMiddle), {}).status();
           },
           C::kDataLoss,
           {"c.pt", "corrupted"}},
  };
}

TEST(ArtefactsCatalogue, CorruptedArtefactsAreDataLossNeverAnAbort) {
  const std::vector<Case> cases = ArtefactCases();
  RunCases(cases, "artefact");
  EXPECT_EQ(cases.size(), 4u);
}

}  // namespace
}  // namespace bevel::catalogue
