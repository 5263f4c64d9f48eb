# bevel: see README.md. Each top-level folder has a README that says what lives there.
exports_files([".clang-format"])

# The layers, bottom to top; each admits only itself and the layers above it, so a dependency
# that climbs fails the build (and so `bazel test //...`). The ground (base/, base/geometry/,
# third_party/) is public. perception (the BEV) and estimation are siblings: neither may use
# the other, and learning uses both.
#   ground -> datasets -> {perception, estimation} -> learning -> experiments -> tools (apps)
# tests/ holds cross-cutting tests and may use any layer.
package_group(
    name = "datasets_and_above",
    packages = [
        "//datasets/...",
        "//perception/...",
        "//estimation/...",
        "//learning/...",
        "//experiments/...",
        "//tools",
        "//tests/...",
    ],
)

package_group(
    name = "perception_and_above",
    packages = [
        "//perception/...",
        "//learning/...",
        "//experiments/...",
        "//tools",
        "//tests/...",
    ],
)

package_group(
    name = "estimation_and_above",
    packages = [
        "//estimation/...",
        "//learning/...",
        "//experiments/...",
        "//tools",
        "//tests/...",
    ],
)

package_group(
    name = "learning_and_above",
    packages = [
        "//learning/...",
        "//experiments/...",
        "//tools",
        "//tests/...",
    ],
)

package_group(
    name = "experiments_and_above",
    packages = [
        "//experiments/...",
        "//tools",
        "//tests/...",
    ],
)
