# Each third_party target links and does real work: these fail first when a Debian package or a
# path in third_party/ is wrong.
cc_test(
    name = "ceres_test",
    size = "small",
    srcs = ["ceres_test.cc"],
    deps = [
        "//third_party:ceres",
        "//third_party:gtest_main",
    ],
)

cc_test(
    name = "libtorch_test",
    size = "small",
    srcs = ["libtorch_test.cc"],
    deps = [
        "//third_party:gtest_main",
        "//third_party:libtorch",
    ],
)

cc_test(
    name = "cairo_png_test",
    size = "small",
    srcs = ["cairo_png_test.cc"],
    linkopts = ["-lfontconfig"],
    deps = [
        "//third_party:cairo",
        "//third_party:gtest_main",
        "//third_party:png",
    ],
)
