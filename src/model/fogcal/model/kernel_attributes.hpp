#pragma once
// Attributes of the hot numeric kernels (the Allan deviation's sums, the count phase's codec):
// FOGCAL_CLONES compiles a function twice, for x86-64-v3 (AVX2, FMA) and the baseline, the one the
// CPU has chosen when the program loads (GCC's target_clones; no -march flag, so the binary runs on
// any x86-64); FOGCAL_INLINE forces a small helper inline into every clone.

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define FOGCAL_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define FOGCAL_CLONES
#endif

#if defined(__GNUC__)
#define FOGCAL_INLINE inline __attribute__((always_inline))
#else
#define FOGCAL_INLINE inline
#endif
