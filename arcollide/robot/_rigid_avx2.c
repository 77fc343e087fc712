/* The observer kernel on four lanes, compiled for AVX2 whatever the build's flags
 * (_rigid_lanes.h); _rigid.c calls it only on a CPU that has AVX2. No FMA: the
 * target is AVX2 alone, so products and sums round as the baseline's. */
#include "_rigid.h"

#ifdef RIGID_HAVE_AVX2
#if defined(__clang__)
#pragma clang attribute push(__attribute__((target("avx2"))), apply_to = function)
#else
#pragma GCC target("avx2")
#endif
#define LANES 4
#define ROWS_NAME observer_rows_avx2
#define SINCOS_NAME sincos_values_avx2
#include "_rigid_lanes.h"
#if defined(__clang__)
#pragma clang attribute pop
#endif
#else
/* nothing on other platforms (ISO C wants a declaration in every unit) */
typedef int rigid_avx2_unused;
#endif
