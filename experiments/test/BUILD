cc_test(
    name = "configs_test",
    srcs = ["configs_test.cc"],
    data = ["//experiments:configs"],
    deps = [
        "//experiments:pipeline",
        "//learning:learning_config",
        "//third_party:gtest_main",
        "//tools/base:file",
        "//tools/base:status_matchers",
    ],
)
