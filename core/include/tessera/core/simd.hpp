// Run-time SIMD dispatch of plain C++ loops by function multi-versioning.
//
// A function marked with one of the macros below is compiled several times,
// once per instruction set, and the dynamic loader binds its callers to the
// best clone the CPU has (GCC's target_clones: an ifunc resolved at load
// time from the CPU's feature bits; no check on the call path). The source
// is written once; the compiler vectorizes each clone for its ISA.
//
//   TESSERA_SIMD_CLONES_AVX2    clones: AVX2, baseline x86-64
//   TESSERA_SIMD_CLONES_AVX512  clones: AVX-512F, AVX2, baseline x86-64
//
// Put the macro before the function's declaration (its definition):
//
//   TESSERA_SIMD_CLONES_AVX2
//   void scale_row(const float* in, float* out, i64 n, float k) { ... }
//
// The clones cover the function's own body: a helper it calls is compiled
// for each ISA only when it is inlined (mark hot helpers always_inline).
//
// Disabled: the macros expand to nothing (one baseline version, no
// dispatch) with compilers other than GCC (the only one this is built and
// tested with), on targets other than x86-64, and in builds configured with
// TESSERA_SIMD=PORTABLE (core/CMakeLists.txt then defines
// TESSERA_SIMD_PORTABLE for tessera::core and everything linking it).
// TESSERA_SIMD_CLONES_ENABLED is 1 when they clone, else 0.
//
// Bit-identical results: a clone may only change how fast a loop runs, never
// its result, so every translation unit that uses these macros must be
// compiled with -ffp-contract=off (CMake: set_source_files_properties(...
// COMPILE_OPTIONS -ffp-contract=off)). Otherwise the AVX2 and AVX-512 clones
// fuse a * b + c into one FMA (one rounding instead of two) and their floats
// differ from the baseline clone's in the last bit. The header cannot check
// the flag: the users' tests compare the dispatched path with a scalar
// reference (tests/geometry/rpc_test.cpp, ProjectManyEqualsScalarProjection),
// and the portable preset builds the baseline alone for side-by-side runs.
//
// Not for hand-written intrinsics: those live in their own translation units
// compiled with target pragmas and are chosen by an explicit CPU check
// (stereo's SGM, sgm_<isa>.cpp).
#pragma once

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(TESSERA_SIMD_PORTABLE)
#define TESSERA_SIMD_CLONES_ENABLED 1
#define TESSERA_SIMD_CLONES_AVX2 __attribute__((target_clones("avx2", "default")))
#define TESSERA_SIMD_CLONES_AVX512 __attribute__((target_clones("avx512f", "avx2", "default")))
#else
#define TESSERA_SIMD_CLONES_ENABLED 0
#define TESSERA_SIMD_CLONES_AVX2
#define TESSERA_SIMD_CLONES_AVX512
#endif
