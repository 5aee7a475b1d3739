# Eigen's ABI follows the compiler's flags: with -mavx (or -march=native on a machine that has it) a
# fixed-size vector is aligned to 32 bytes instead of 16, and heap blocks come from malloc or from Eigen's
# own aligned allocator depending on the flags; a program whose flags differ from the library's then frees
# the library's vectors the other way (a crash in ~Simulator with -march=native) and lays its structs out
# otherwise. So every kappa target carries one setting, whatever the flags of kappa's build or of the
# program built on it:
#  - EIGEN_MAX_ALIGN_BYTES=16: no type is assumed aligned beyond 16 bytes (SSE's, Eigen's default on x86-64
#    without AVX), so fixed-size types have one layout everywhere;
#  - EIGEN_MALLOC_ALREADY_ALIGNED=0: every heap block comes from Eigen's own aligned allocator, which
#    records where its block starts, so either side frees what the other allocated, and a side built for
#    AVX still gets 32-byte blocks for its own kernels (with 1, plain malloc's 16-byte blocks made an AVX
#    matrix product fault).
# kappa/framework/eigen_settings.h refuses a translation unit that sees other values (a program defining
# its own). With the default flags the code kappa computes is unchanged (the same alignment, the same
# arithmetic).
target_compile_definitions(kappa_framework PUBLIC EIGEN_MAX_ALIGN_BYTES=16 EIGEN_MALLOC_ALREADY_ALIGNED=0)
