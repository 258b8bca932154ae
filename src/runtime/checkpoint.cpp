#include "src/runtime/checkpoint.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <optional>
#include <regex>
#include <unordered_map>

#include "src/util/checksum.h"
#include "src/util/error.h"
#include "src/util/files.h"

namespace ms::runtime {
namespace fs = std::filesystem;

namespace {

constexpr unsigned kLegacyCheckSeconds = 600;

std::string describe(const torch::Tensor& t) {
  return fmt::format("[{}] {}", fmt::join(t.sizes(), ", "), c10::toString(t.scalar_type()));
}

// First line of a LibTorch error: the rest is a C++ backtrace. Some start with a newline.
std::string first_line(const std::string& text) {
  const size_t start = std::min(text.find_first_not_of(" \n"), text.size());
  return text.substr(start, text.find('\n', start) - start);
}

}  // namespace

std::vector<std::pair<std::string, torch::Tensor>> module_tensors(const NamedModules& modules) {
  std::vector<std::pair<std::string, torch::Tensor>> tensors;
  for (const auto& [name, module] : modules) {
    for (const auto& item : module->named_parameters()) tensors.emplace_back(name + "." + item.key(), item.value());
    for (const auto& item : module->named_buffers()) tensors.emplace_back(name + "." + item.key(), item.value());
  }
  return tensors;
}

void write_module_tensors(torch::serialize::OutputArchive& archive, const NamedModules& modules) {
  c10::Dict<std::string, torch::Tensor> dict;
  for (const auto& [name, tensor] : module_tensors(modules)) dict.insert(name, tensor.detach());
  archive.write("model", c10::IValue(dict));
}

void read_module_tensors(torch::serialize::InputArchive& archive, const NamedModules& modules,
                         const std::string& source) {
  c10::IValue value;
  if (!archive.try_read("model", value) || !value.isGenericDict())
    throw DataError(source + ": not a motionstream checkpoint (no model tensors)");
  std::unordered_map<std::string, torch::Tensor> saved;
  std::vector<std::string> saved_order;
  for (const auto& entry : value.toGenericDict()) {
    if (!entry.key().isString() || !entry.value().isTensor())
      throw DataError(source + ": not a motionstream checkpoint (its model entries are not named tensors)");
    saved_order.push_back(entry.key().toStringRef());
    saved.emplace(saved_order.back(), entry.value().toTensor());
  }
  const auto expected = module_tensors(modules);
  for (const auto& [name, tensor] : expected) {
    const auto found = saved.find(name);
    if (found == saved.end())
      throw DataError(fmt::format("{}: tensor '{}' {} of the model is missing from the checkpoint "
                                  "(a different architecture?)", source, name, describe(tensor)));
    if (!found->second.sizes().equals(tensor.sizes()) || found->second.scalar_type() != tensor.scalar_type())
      throw DataError(fmt::format("{}: tensor '{}' is {} in the checkpoint but {} in the model "
                                  "(a different architecture?)", source, name, describe(found->second),
                                  describe(tensor)));
  }
  if (saved.size() != expected.size()) {
    std::unordered_map<std::string, bool> known;
    for (const auto& item : expected) known.emplace(item.first, true);
    for (const auto& name : saved_order)
      if (!known.count(name))
        throw DataError(fmt::format("{}: tensor '{}' {} of the checkpoint does not exist in the model "
                                    "(a different architecture?)", source, name, describe(saved.at(name))));
  }
  torch::NoGradGuard no_grad;
  for (auto& [name, tensor] : expected) tensor.copy_(saved.at(name));
}

void write_archive(const fs::path& path, torch::serialize::OutputArchive& archive) {
  std::string bytes;
  archive.save_to([&](const void* data, size_t size) {
    bytes.append(static_cast<const char*>(data), size);
    return size;
  });
  // LibTorch's reader skips the CRCs of its zip entries: without the trailer a damaged
  // tensor would load silently.
  const std::string trailer = checksum_trailer(bytes);
  write_file_atomic(path, [&](std::ostream& out) { out << bytes << trailer; });
}

namespace {

torch::serialize::InputArchive load_archive_bytes(const std::string& bytes, const std::string& name,
                                                  const c10::Device& device) {
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(bytes.data(), bytes.size(), device);
  } catch (const c10::Error& e) {
    throw DataError(name + ": not a readable checkpoint (truncated or corrupt?): " +
                    first_line(e.what_without_backtrace()));
  } catch (const std::exception& e) {
    // LibTorch's unpickler also throws the standard library's errors on damaged bytes
    // (found by tests/fuzz/checkpoint_fuzz.cpp: a vector index out of range).
    throw DataError(name + ": not a readable checkpoint (truncated or corrupt?): " + first_line(e.what()));
  }
  return archive;
}

// The child's address space: what it has (the parent's mappings, the file's bytes) plus
// room for the tensors. A damaged length once made LibTorch's unpickler grow a buffer to
// 4 GiB for a 2 KB file; with the limit that is a bad_alloc. Not under AddressSanitizer,
// whose shadow memory needs terabytes of address space.
void limit_address_space(size_t file_size) {
#if !defined(__SANITIZE_ADDRESS__) && !(defined(__has_feature) && __has_feature(address_sanitizer))
  std::ifstream statm("/proc/self/statm");
  size_t pages = 0;
  if (!(statm >> pages)) return;
  const rlim_t limit = pages * static_cast<size_t>(::sysconf(_SC_PAGESIZE)) + 2 * file_size + (size_t{1} << 30);
  const rlimit address_space{limit, limit};
  ::setrlimit(RLIMIT_AS, &address_space);
#else
  (void)file_size;
#endif
}

// Loads unchecked bytes in a child process: on damaged bytes LibTorch's TorchScript reader
// can crash (a SEGV in ScriptTypeParser::parseClassConstant from one flipped bit, found by
// fuzzing), which must not take the caller with it. The child only reads; its error, if
// it throws one, comes back through a pipe.
void check_loads_in_child(const std::string& bytes, const std::string& name) {
  int channel[2];
  if (::pipe(channel) != 0) throw DataError(name + ": cannot check it: pipe: " + std::strerror(errno));
  std::fflush(nullptr);
  const pid_t child = ::fork();
  if (child < 0) {
    const std::string reason = std::strerror(errno);
    ::close(channel[0]);
    ::close(channel[1]);
    throw DataError(name + ": cannot check it: fork: " + reason);
  }
  if (child == 0) {
    ::close(channel[0]);
    ::alarm(kLegacyCheckSeconds);
    limit_address_space(bytes.size());
    int code = 0;
    std::string message;
    try {
      auto archive = load_archive_bytes(bytes, name, torch::kCPU);
      c10::IValue format;
      if (!archive.try_read("format", format) || !format.isInt())
        throw DataError(name + ": not a motionstream checkpoint (no 'format' entry)");
    } catch (const std::exception& e) {
      message = e.what();
      code = 1;
    }
    for (size_t done = 0; done < message.size();) {
      const ssize_t n = ::write(channel[1], message.data() + done, message.size() - done);
      if (n <= 0) break;
      done += static_cast<size_t>(n);
    }
    ::_exit(code);
  }
  ::close(channel[1]);
  std::string message;
  char buffer[4096];
  for (ssize_t n; (n = ::read(channel[0], buffer, sizeof buffer)) != 0;) {
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) break;
    message.append(buffer, static_cast<size_t>(n));
  }
  ::close(channel[0]);
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {}
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return;
  if (WIFEXITED(status)) throw DataError(message.empty() ? name + ": not a readable checkpoint" : message);
  const int number = WTERMSIG(status);
  if (number == SIGALRM)
    throw DataError(fmt::format("{}: not a readable checkpoint: LibTorch's reader did not finish within {} s",
                                name, kLegacyCheckSeconds));
  throw DataError(fmt::format("{}: not a readable checkpoint (damaged): LibTorch's reader crashed on it ({})", name,
                              strsignal(number)));
}

}  // namespace

torch::serialize::InputArchive read_archive(const fs::path& path, const c10::Device& device) {
  std::string bytes = read_file(path);
  if (!strip_checksum_trailer(bytes, path.string()))
    throw DataError(path.string() + ": has no checksum trailer (a checkpoint from before motionstream wrote one, "
                    "or not a checkpoint): `motionstream checkpoint seal " + path.string() +
                    "` checks that it loads and adds one");
  return load_archive_bytes(bytes, path.string(), device);
}

bool seal_checkpoint(const fs::path& path) {
  std::string bytes = read_file(path);
  if (strip_checksum_trailer(bytes, path.string())) return false;
  check_loads_in_child(bytes, path.string());
  write_file_atomic(path, [&](std::ostream& out) { out << bytes << checksum_trailer(bytes); });
  read_archive(path, torch::kCPU);  // what every reader will now do
  return true;
}

void load_module_weights(const fs::path& path, const NamedModules& modules, const c10::Device& device) {
  auto archive = read_archive(path, device);
  read_module_tensors(archive, modules, path.string());
}

fs::path CheckpointDirectory::step_path(int64_t step) const {
  return dir_ / fmt::format("step_{:08d}.pt", step);
}

std::vector<std::pair<int64_t, fs::path>> CheckpointDirectory::step_checkpoints() const {
  static const std::regex pattern(R"(step_(\d+)\.pt)");
  std::vector<std::pair<int64_t, fs::path>> found;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (entry.is_regular_file() && std::regex_match(name, match, pattern))
      found.emplace_back(std::stoll(match[1].str()), entry.path());
  }
  std::sort(found.begin(), found.end());
  return found;
}

std::optional<fs::path> CheckpointDirectory::latest() const {
  const auto all = step_checkpoints();
  if (all.empty()) return std::nullopt;
  return all.back().second;
}

void CheckpointDirectory::prune(int64_t keep) const {
  const auto all = step_checkpoints();
  for (size_t i = 0; i + static_cast<size_t>(keep) < all.size(); ++i) {
    std::error_code ec;
    fs::remove(all[i].second, ec);
    if (ec) throw DataError(all[i].second.string() + ": cannot remove old checkpoint: " + ec.message());
  }
}

void CheckpointDirectory::remove_stale_temporaries() const {
  // write_file_atomic's temporaries: ".<name>.tmp<pid>"
  static const std::regex pattern(R"(\..+\.pt\.tmp\d+)");
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_, ec))
    if (std::regex_match(entry.path().filename().string(), pattern)) fs::remove(entry.path(), ec);
}

std::filesystem::path trained_checkpoint(const std::filesystem::path& stage_dir, const std::string& stage) {
  CheckpointDirectory dir(stage_dir / "checkpoints");
  if (std::filesystem::exists(dir.best_path())) return dir.best_path();
  if (auto latest = dir.latest()) return *latest;
  throw UsageError("no " + stage + " checkpoint in " + dir.path().string() + " (run `motionstream train " + stage + "`)");
}

}  // namespace ms::runtime
