// Which CPU kernels LibTorch runs, pinned so that a model trains to the same numbers on any
// x86-64 machine with AVX2 (docs/reproducibility.md).
//
// LibTorch picks kernels by the machine's instruction set: ATen's vectorized kernels
// (ATEN_CPU_CAPABILITY: default, avx2, avx512) and oneDNN's convolutions (DNNL_MAX_CPU_ISA).
// Kernels for different widths sum in a different order, so on one machine a short demo
// training gives different weights with oneDNN at AVX2 and at AVX-512 (measured in the doc).
// Linking this library (every bevel target that runs LibTorch does, through learning:model)
// caps both at AVX2 before main runs, unless the environment already names a cap: a user's
// choice wins, and is reported.
//
// Two more inputs change the numbers and are reported rather than pinned: LibTorch's
// intra-op thread count (TrainConfig.intra_op_threads) and the BLAS library behind
// libblas.so.3, which Debian's alternatives choose (ATLAS, OpenBLAS or the reference BLAS).
#ifndef BEVEL_LEARNING_CPU_KERNELS_H_
#define BEVEL_LEARNING_CPU_KERNELS_H_

#include <string>

namespace bevel::learning {

// The caps in effect and the BLAS this process loaded, in words:
// "ATen avx2, oneDNN AVX2, BLAS atlas/libblas.so.3.10.3" (the BLAS path relative to the
// library folder; "BLAS not loaded" before LibTorch is).
std::string DescribeCpuKernels();

// The BLAS library file this process has mapped (its real path), or "" if none is.
std::string LoadedBlas();

}  // namespace bevel::learning

#endif  // BEVEL_LEARNING_CPU_KERNELS_H_
