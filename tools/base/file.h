// File helpers whose errors name the path: reading whole files, atomic writes, directories.
#ifndef BEVEL_TOOLS_BASE_FILE_H_
#define BEVEL_TOOLS_BASE_FILE_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel {

// The whole file. kNotFound if it does not exist, kPermissionDenied or kInternal otherwise.
absl::StatusOr<std::string> ReadFileToString(const std::string& path);

// Writes `contents` to a temporary file beside `path`, flushes it to disk and renames it over
// `path`, so that readers see the old file or the new one, never a torn one. Creates missing
// parent directories.
absl::Status WriteFileAtomically(const std::string& path, absl::string_view contents);

// mkdir -p.
absl::Status MakeDirectories(const std::string& path);

bool FileExists(const std::string& path);

}  // namespace bevel

#endif  // BEVEL_TOOLS_BASE_FILE_H_
