// motionstream: one binary, git-style subcommands (see `motionstream help`).
#include <spdlog/spdlog.h>

#include <algorithm>
#include <exception>
#include <iostream>
#include <sstream>

#include "src/cli/command.h"
#include "src/cli/process_policy.h"
#include "src/util/error.h"

namespace {

void print_help(std::ostream& out) {
  auto list = ms::cli::commands();
  std::sort(list.begin(), list.end(), [](const auto& a, const auto& b) { return a.name < b.name; });
  out << "usage: motionstream <command> [options]   (motionstream <command> --help for its options)\n\n"
      << "commands:\n";
  for (const auto& c : list) out << "  " << c.name << std::string(std::max<size_t>(2, 22 - c.name.size()), ' ')
                                 << c.summary << "\n";
}

// The command whose words match the longest prefix of argv[1..].
const ms::cli::Command* find_command(int argc, char** argv, int& words) {
  const ms::cli::Command* best = nullptr;
  words = 0;
  for (const auto& c : ms::cli::commands()) {
    std::istringstream in(c.name);
    std::string word;
    int n = 0;
    bool match = true;
    while (in >> word) {
      if (1 + n >= argc || word != argv[1 + n]) { match = false; break; }
      ++n;
    }
    if (match && n > words) { best = &c; words = n; }
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  ms::cli::remember_command_line(argv);
  if (argc < 2 || std::string(argv[1]) == "help" || std::string(argv[1]) == "--help" ||
      std::string(argv[1]) == "-h") {
    print_help(std::cout);
    return argc < 2 ? ms::kExitUsage : 0;
  }
  int words = 0;
  const ms::cli::Command* command = find_command(argc, argv, words);
  if (!command) {
    std::cerr << "motionstream: unknown command '" << argv[1] << (argc > 2 ? std::string(" ") + argv[2] : "")
              << "'\n\n";
    print_help(std::cerr);
    return ms::kExitUsage;
  }
  // The command sees its own name as argv[0], then its options.
  std::string program = "motionstream " + command->name;
  std::vector<char*> args{program.data()};
  for (int i = 1 + words; i < argc; ++i) args.push_back(argv[i]);
  try {
    return command->run(static_cast<int>(args.size()), args.data());
  } catch (const ms::UsageError& e) {
    std::cerr << "motionstream " << command->name << ": error: " << e.what() << std::endl;
    return ms::kExitUsage;
  } catch (const ms::DataError& e) {
    std::cerr << "motionstream " << command->name << ": error: " << e.what() << std::endl;
    return ms::kExitData;
  } catch (const std::exception& e) {
    std::cerr << "motionstream " << command->name << ": internal error: " << e.what() << std::endl;
    return 3;
  }
}
