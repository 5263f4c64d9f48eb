/* libbevel_refiner.so exports the public API (include/bevel/refiner.h) and nothing else: the
   model, LibTorch glue, protobuf messages and bevel's internals stay private to the library. */
{
  global:
    extern "C++" {
      bevel::refiner::*;
    };
  local:
    *;
};
