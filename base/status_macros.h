// Status helpers that Debian's Abseil 20220623 lacks.
//
//   absl::StatusOr<Table> LoadTable(const std::string& path) {
//     BEVEL_ASSIGN_OR_RETURN(std::string text, ReadFile(path));
//     BEVEL_RETURN_IF_ERROR(Validate(text));
//     ...
//   }
#ifndef BEVEL_BASE_STATUS_MACROS_H_
#define BEVEL_BASE_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace bevel {

// Returns `status` with `context` prepended to its message ("context: message"), keeping the
// code. An OK status stays OK.
absl::Status Annotate(const absl::Status& status, absl::string_view context);

}  // namespace bevel

#define BEVEL_STATUS_CONCAT_INNER_(a, b) a##b
#define BEVEL_STATUS_CONCAT_(a, b) BEVEL_STATUS_CONCAT_INNER_(a, b)

// Evaluates `expr` (an absl::Status) and returns it from the enclosing function if not OK.
#define BEVEL_RETURN_IF_ERROR(expr)                \
  do {                                             \
    ::absl::Status bevel_status_ = (expr);         \
    if (!bevel_status_.ok()) return bevel_status_; \
  } while (false)

// Evaluates `expr` (an absl::StatusOr<T>); on error returns its status, else moves the value
// into `lhs`, which may be a declaration (`auto x`, `const Foo& y` is not allowed).
#define BEVEL_ASSIGN_OR_RETURN(lhs, expr) \
  BEVEL_ASSIGN_OR_RETURN_IMPL_(BEVEL_STATUS_CONCAT_(bevel_statusor_, __LINE__), lhs, expr)

#define BEVEL_ASSIGN_OR_RETURN_IMPL_(statusor, lhs, expr)  \
  auto statusor = (expr);                                  \
  if (!statusor.ok()) return std::move(statusor).status(); \
  lhs = std::move(statusor).value()

#endif  // BEVEL_BASE_STATUS_MACROS_H_
