#pragma once
/// \file
/// \brief Exception types. Thrown only at construction, configuration or load time,
/// never from hot paths; the object that threw is left as it was.

#include <stdexcept>
#include <string>

namespace bmpc {

/// Base of every exception thrown by bmpc.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// An impossible hyperparameter or option.
class ConfigError : public Error {
 public:
  using Error::Error;
};

/// A run-time size that does not match the compile-time dimensions.
class SizeError : public Error {
 public:
  using Error::Error;
};

/// A non-finite value where only finite values are meaningful.
class NumericError : public Error {
 public:
  using Error::Error;
};

/// Throws SizeError naming the argument, the expected and the actual size.
inline void check_size(const char* what, long expected, long actual) {
  if (expected != actual) {
    throw SizeError(std::string(what) + ": expected size " + std::to_string(expected) +
                    ", got " + std::to_string(actual));
  }
}

}  // namespace bmpc
