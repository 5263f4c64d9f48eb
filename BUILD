# bevel: see README.md. Each top-level folder has a README that says what lives there.
exports_files([".clang-format"])
