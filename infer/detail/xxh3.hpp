// XXH3-64, the native model file's checksum: Debian's libxxhash-dev used
// header-only (XXH_INLINE_ALL), so libplies_infer.a and whoever embeds it
// link nothing more. In detail/: not installed (no public header needs it).
#pragma once

// GCC 12 reports -Wmaybe-uninitialized inside its own AVX-512 intrinsics
// (the `__Y = __Y` idiom) when xxhash's AVX-512 loop is inlined; the AVX2
// loop is as fast for files of a few MB and warns about nothing.
#if defined(__AVX512F__) && !defined(XXH_VECTOR)
#define XXH_VECTOR XXH_AVX2
#endif
#define XXH_INLINE_ALL
#include <xxhash.h>
