# An example built the way another team builds against bevel: the public header folder and
# libbevel_refiner.so, nothing else of bevel's.
cc_import(
    name = "bevel_refiner_so",
    shared_library = "//learning/refiner:libbevel_refiner.so",
)

cc_binary(
    name = "refine_example",
    srcs = ["refine_example.cc"],
    deps = [
        ":bevel_refiner_so",
        "//learning/refiner:refiner_headers",
    ],
)

sh_test(
    name = "refine_example_test",
    size = "medium",
    srcs = ["refine_example_test.sh"],
    args = [
        "$(location :refine_example)",
        "$(location //learning/refiner/test:make_test_checkpoint)",
    ],
    data = [
        ":refine_example",
        "//learning/refiner:libbevel_refiner.so",
        "//learning/refiner/test:make_test_checkpoint",
    ],
)
