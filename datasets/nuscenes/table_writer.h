// Writes the 13 nuScenes tables as JSON files the official devkit loads: the synthetic world's
// output and the tests' hand-made datasets. Driven by schema.h and written through
// base/json.h: numbers in a form that reads back bit-identical, and a non-finite number is
// an error naming the table, the record and the field, never a file the devkit cannot read.
#ifndef BEVEL_DATASETS_NUSCENES_TABLE_WRITER_H_
#define BEVEL_DATASETS_NUSCENES_TABLE_WRITER_H_

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "datasets/nuscenes/tables.h"

namespace bevel::nuscenes {

// Writes <dataroot>/<version>/<table>.json for all 13 tables, each atomically. SampleData's
// filename must point at storage that outlives the call.
absl::Status WriteTables(const std::string& dataroot, const std::string& version,
                         const Tables& tables);

// One table as JSON text (exposed for tests that corrupt it).
absl::StatusOr<std::string> TableJson(const Tables& tables, const std::string& table);

}  // namespace bevel::nuscenes

#endif  // BEVEL_DATASETS_NUSCENES_TABLE_WRITER_H_
