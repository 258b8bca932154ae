// Errors a user can cause. Each carries the exit code the CLI returns and a message
// that names the file, key or line at fault; main() prints it once and exits.
#pragma once
#include <stdexcept>
#include <string>

namespace ms {

// Wrong command line, config key, type or range: exit code 2, before any work.
class UsageError : public std::runtime_error {
 public:
  explicit UsageError(const std::string& message) : std::runtime_error(message) {}
};

// Bad input data (dataset files, checkpoints, arrays): exit code 1.
class DataError : public std::runtime_error {
 public:
  explicit DataError(const std::string& message) : std::runtime_error(message) {}
};

constexpr int kExitData = 1;
constexpr int kExitUsage = 2;

}  // namespace ms
