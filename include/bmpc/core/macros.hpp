#pragma once
/// \file
/// \brief Library-wide macros: debug assertions and the real-time marker.

#include <cstdio>
#include <cstdlib>

/// Precondition check on hot paths. Active unless NDEBUG or BMPC_NO_ASSERT is defined;
/// hot paths are noexcept, so a violated precondition aborts with the location.
#if defined(NDEBUG) || defined(BMPC_NO_ASSERT)
#define BMPC_ASSERT(cond, msg) ((void)0)
#else
#define BMPC_ASSERT(cond, msg)                                                             \
  ((cond) ? (void)0                                                                        \
          : (std::fprintf(stderr, "%s:%d: bmpc assertion failed: %s (%s)\n", __FILE__,   \
                          __LINE__, msg, #cond),                                           \
             std::abort()))
#endif

/// Marks a function that must not allocate, lock or block (checked by a real-time
/// sanitizer where the compiler supports [[clang::nonblocking]]).
#if defined(__clang__) && defined(__has_cpp_attribute)
#if __has_cpp_attribute(clang::nonblocking)
#define BMPC_NONBLOCKING [[clang::nonblocking]]
#endif
#endif
#ifndef BMPC_NONBLOCKING
#define BMPC_NONBLOCKING
#endif

/// Inlines every call in the marked function's body (GCC and Clang), for per-element
/// loops whose vector exponential the compiler would otherwise call once per packet.
#if defined(__GNUC__)
#define BMPC_FLATTEN __attribute__((flatten))
#else
#define BMPC_FLATTEN
#endif
