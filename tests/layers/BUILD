# The layer checker (tools/check_layers.sh, run by .ci/run on the whole tree) on small trees
# made to break each rule.
sh_test(
    name = "check_layers_test",
    size = "small",
    srcs = ["check_layers_test.sh"],
    args = ["$(location //tools:check_layers.sh)"],
    data = ["//tools:check_layers.sh"],
)
