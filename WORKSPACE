# bevel: every external repository resolves to a local path. Nothing is downloaded; the
# Debian packages named in tools/setup_debian.sh provide all of it (see third_party/README.md).
workspace(name = "bevel")

# Bazel 4.2.3's own tools load these by name.
local_repository(name = "rules_cc", path = "third_party/rules_cc")
local_repository(name = "rules_java", path = "/usr/share/bazel/rules/java")
local_repository(name = "platforms", path = "/usr/share/bazel/tools/platforms")
local_repository(name = "bazel_skylib", path = "/usr/share/bazel/tools/skylib")
local_repository(name = "remote_coverage_tools", path = "third_party/remote_coverage_tools")

# Header-only Eigen from libeigen3-dev.
new_local_repository(
    name = "eigen",
    build_file = "//third_party/eigen:eigen.BUILD",
    path = "/usr/include/eigen3",
)

# LibTorch: Debian's CPU build, or the official distribution named by
# --repo_env=BEVEL_LIBTORCH=/path/to/libtorch (third_party/libtorch/README.md).
load("//third_party/libtorch:libtorch.bzl", "libtorch_repository")

libtorch_repository(name = "libtorch")

# The shared reference folder beside the checkout: test fixtures (real nuScenes data,
# non-commercial, never copied into this repository) and the official splits.
new_local_repository(
    name = "shared",
    build_file_content = """
package(default_visibility = ["//visibility:public"])

filegroup(
    name = "fixtures",
    srcs = glob(["fixtures/**"]),
)
""",
    path = "../shared",
)
