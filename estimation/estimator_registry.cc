#include "estimation/estimator_registry.h"

#include <algorithm>
#include <cstdio>
#include <cstdlib>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace bevel::estimation {
namespace {

// In rank order. Leaked on purpose: registrations run at static initialization in any order,
// and lookups may run during static destruction.
std::vector<EstimatorFamily>& Families() {
  static auto* families = new std::vector<EstimatorFamily>();
  return *families;
}

[[noreturn]] void DieRegistering(const std::string& what) {
  std::fprintf(stderr, "bevel estimator registry: %s\n", what.c_str());
  std::abort();
}

bool IsColumnName(const std::string& name) {
  return !name.empty() && std::all_of(name.begin(), name.end(), [](char c) {
    return absl::ascii_islower(c) || absl::ascii_isdigit(c) || c == '_';
  });
}

}  // namespace

bool RegisterEstimators(EstimatorFamily family) {
  if (family.methods.empty() || !family.estimate) DieRegistering("a family without methods");
  for (const EstimatorMethod& m : family.methods) {
    if (!IsColumnName(m.name)) DieRegistering(absl::StrCat("bad method name '", m.name, "'"));
    if (FindEstimator(m.name) != nullptr) {
      DieRegistering(absl::StrCat("method '", m.name, "' registered twice"));
    }
  }
  for (const EstimatorFamily& f : Families()) {
    if (f.rank == family.rank) {
      DieRegistering(absl::StrCat("rank ", family.rank, " of '", family.methods[0].name,
                                  "' already held by '", f.methods[0].name, "'"));
    }
  }
  // Kept in rank order, so that the per-window lookups need not sort.
  auto& families = Families();
  const auto at =
      std::upper_bound(families.begin(), families.end(), family.rank,
                       [](int rank, const EstimatorFamily& f) { return rank < f.rank; });
  families.insert(at, std::move(family));
  return true;
}

std::vector<const EstimatorFamily*> RegisteredEstimators(bool with_points) {
  std::vector<const EstimatorFamily*> out;
  for (const EstimatorFamily& f : Families()) {
    if (with_points || !f.needs_points) out.push_back(&f);
  }
  return out;
}

std::vector<std::string> EstimatorNames(bool with_points) {
  std::vector<std::string> names;
  for (const EstimatorFamily* f : RegisteredEstimators(with_points)) {
    for (const EstimatorMethod& m : f->methods) names.push_back(m.name);
  }
  return names;
}

const EstimatorMethod* FindEstimator(const std::string& name) {
  for (const EstimatorFamily& f : Families()) {
    for (const EstimatorMethod& m : f.methods) {
      if (m.name == name) return &m;
    }
  }
  return nullptr;
}

std::vector<std::pair<std::string, Estimate>> EstimateAll(const EstimatorInput& input,
                                                          bool with_points) {
  std::vector<std::pair<std::string, Estimate>> out;
  for (const EstimatorFamily* f : RegisteredEstimators(with_points)) {
    const std::vector<Estimate> estimates = f->estimate(input);
    if (estimates.size() != f->methods.size()) {
      DieRegistering(absl::StrCat("'", f->methods[0].name, "' returned ", estimates.size(),
                                  " estimates for ", f->methods.size(), " methods"));
    }
    for (size_t i = 0; i < f->methods.size(); ++i)
      out.emplace_back(f->methods[i].name, estimates[i]);
  }
  return out;
}

absl::StatusOr<Estimate> EstimateByName(const std::string& name, const EstimatorInput& input) {
  for (const EstimatorFamily* f : RegisteredEstimators(/*with_points=*/true)) {
    for (size_t i = 0; i < f->methods.size(); ++i) {
      if (f->methods[i].name == name) return f->estimate(input)[i];
    }
  }
  return absl::NotFoundError(absl::StrCat("no velocity estimator '", name, "'; registered: ",
                                          absl::StrJoin(EstimatorNames(true), ", ")));
}

}  // namespace bevel::estimation
